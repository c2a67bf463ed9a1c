-- Field frames of a result, one row each (read and served one by one, never as one
-- document); `results.frames` then keeps the header (geometry) with an empty list.
CREATE TABLE result_frames (
    case_hash TEXT NOT NULL REFERENCES results (case_hash) ON DELETE CASCADE,
    idx       INTEGER NOT NULL,
    frame     TEXT NOT NULL,           -- catapult::solver::FieldFrame JSON
    PRIMARY KEY (case_hash, idx)
);

-- Times a job was running when its process died (claimed, never finished, no graceful
-- release). A job with one is run alone; a second one fails it.
ALTER TABLE cases ADD COLUMN crashes INTEGER NOT NULL DEFAULT 0;
ALTER TABLE studies ADD COLUMN crashes INTEGER NOT NULL DEFAULT 0;

-- New records per hour are bounded: count them by time.
CREATE INDEX cases_by_created ON cases (created_at);
CREATE INDEX studies_by_created ON studies (created_at);
