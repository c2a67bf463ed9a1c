-- Issue 17: a study's evaluations as jobs of their own, and identical cases computed once.
--
-- * kind `batch`: a chunk of a study's cases (its document a JSON list of cases) that any
--   worker claims; `batches` names the study whose driver queued it.
-- * `inflight`: which queued or running job computes each case hash (a case job or a
--   batch); a submission whose hash is there waits on that job instead of running again.
-- * `jobs.follows`: a case job waiting on the job that computes its hash (never claimed;
--   it ends when that job ends, with the same result).
-- * `batch_failures`: the runs of a batch that failed, and why (a run that succeeded is
--   in `results`).
--
-- SQLite cannot change a CHECK constraint: `jobs` is rebuilt with the new kind and
-- column, every row keeping its rowid (the arrival order). No table references `jobs`.
CREATE TABLE jobs_new (
    id               TEXT PRIMARY KEY NOT NULL,
    kind             TEXT NOT NULL CHECK (kind IN ('case','study','batch')),
    name             TEXT NOT NULL,
    document         TEXT NOT NULL,    -- the validated case or study, defaults filled
    status           TEXT NOT NULL CHECK (status IN ('queued','running','succeeded','failed','cancelled')),
    progress         REAL NOT NULL DEFAULT 0,
    error            TEXT,
    priority         INTEGER NOT NULL DEFAULT 0,   -- higher is claimed first
    created_at       INTEGER NOT NULL, -- ms since the Unix epoch
    started_at       INTEGER,
    finished_at      INTEGER,
    lease_owner      TEXT,             -- the worker that holds it while running
    lease_expires_at INTEGER,          -- renewed by the owner's heartbeat
    attempts         INTEGER NOT NULL DEFAULT 0,
    crashes          INTEGER NOT NULL DEFAULT 0,
    follows          TEXT              -- the job that computes this case's hash
);
INSERT INTO jobs_new (rowid, id, kind, name, document, status, progress, error, priority,
                      created_at, started_at, finished_at, lease_owner, lease_expires_at,
                      attempts, crashes)
SELECT rowid, id, kind, name, document, status, progress, error, priority,
       created_at, started_at, finished_at, lease_owner, lease_expires_at, attempts, crashes
FROM jobs ORDER BY rowid;
DROP TABLE jobs;
ALTER TABLE jobs_new RENAME TO jobs;
CREATE INDEX jobs_by_claim ON jobs (kind, status, priority DESC, created_at);
CREATE INDEX jobs_by_status ON jobs (status, kind);
CREATE INDEX jobs_by_kind_created ON jobs (kind, created_at);
CREATE INDEX jobs_by_follows ON jobs (follows) WHERE follows IS NOT NULL;

CREATE TABLE batches (
    id       TEXT PRIMARY KEY NOT NULL, -- the job's id
    study_id TEXT,                      -- the study whose driver queued it (NULL: none)
    size     INTEGER NOT NULL           -- cases in it
);
CREATE INDEX batches_by_study ON batches (study_id);

CREATE TABLE inflight (
    case_hash TEXT PRIMARY KEY NOT NULL,
    job_id    TEXT NOT NULL             -- the queued or running job that computes it
);
CREATE INDEX inflight_by_job ON inflight (job_id);

CREATE TABLE batch_failures (
    job_id    TEXT NOT NULL,
    case_hash TEXT NOT NULL,
    error     TEXT NOT NULL,
    PRIMARY KEY (job_id, case_hash)
);
