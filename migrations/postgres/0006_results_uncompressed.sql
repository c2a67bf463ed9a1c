-- A result's series (and an axisymmetric result's frames) is megabytes of JSON text.
-- Compressed in the backend that inserts it (TOAST, even with lz4), it costs the server
-- tens of milliseconds of CPU per result, which every read of a 2-core server then waits
-- behind. Stored out of line and uncompressed (EXTERNAL), it costs disk instead.
ALTER TABLE results ALTER COLUMN series SET STORAGE EXTERNAL;
ALTER TABLE results ALTER COLUMN frames SET STORAGE EXTERNAL;
