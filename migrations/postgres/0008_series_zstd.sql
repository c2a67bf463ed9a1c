-- A result's series is megabytes of JSON text (16 columns of full-precision numbers).
-- It is now stored zstd-compressed (level 1: a third of the size), compressed by the
-- solver thread that made it and not by the server's backend, and sent as stored to
-- clients that accept zstd: a third of the rows, chunks and WAL the insert wrote. A row
-- written before keeps its text in `series`; a new row has `series` empty. Already
-- compressed, it is stored out of line as is (EXTERNAL: TOAST would try again).
ALTER TABLE results ADD COLUMN series_zstd BYTEA;
ALTER TABLE results ALTER COLUMN series_zstd SET STORAGE EXTERNAL;
