-- A result's series is megabytes of JSON text (16 columns of full-precision numbers).
-- It is now stored zstd-compressed (level 1: a third of the size), compressed by the
-- solver thread that made it, and sent as stored to clients that accept zstd. A row
-- written before keeps its text in `series`; a new row has `series` empty.
ALTER TABLE results ADD COLUMN series_zstd BLOB;
