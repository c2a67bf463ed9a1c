-- The twin of SQLite's migrations/0004_batches.sql (issue 17): a study's evaluations as
-- jobs of their own (kind `batch`), and identical cases computed once (`inflight`,
-- `jobs.follows`). See that file for what each table means.
ALTER TABLE jobs DROP CONSTRAINT jobs_kind_check;
ALTER TABLE jobs ADD CONSTRAINT jobs_kind_check CHECK (kind IN ('case','study','batch'));
ALTER TABLE jobs ADD COLUMN follows TEXT;   -- the job that computes this case's hash
CREATE INDEX jobs_by_follows ON jobs (follows) WHERE follows IS NOT NULL;

CREATE TABLE batches (
    id       TEXT PRIMARY KEY NOT NULL,  -- the job's id
    study_id TEXT,                       -- the study whose driver queued it (NULL: none)
    size     BIGINT NOT NULL             -- cases in it
);
CREATE INDEX batches_by_study ON batches (study_id);

CREATE TABLE inflight (
    case_hash TEXT PRIMARY KEY NOT NULL,
    job_id    TEXT NOT NULL              -- the queued or running job that computes it
);
CREATE INDEX inflight_by_job ON inflight (job_id);

CREATE TABLE batch_failures (
    job_id    TEXT NOT NULL,
    case_hash TEXT NOT NULL,
    error     TEXT NOT NULL,
    PRIMARY KEY (job_id, case_hash)
);
