-- The store's schema on PostgreSQL, in one step: the same tables and columns as the
-- SQLite migrations of `migrations/` reach (0001_init .. 0003_jobs), in PostgreSQL's
-- types: ms timestamps and counts BIGINT, fractions DOUBLE PRECISION, flags BOOLEAN.
-- `jobs.seq` orders jobs created in the same millisecond by arrival (SQLite's rowid).

-- Results of finished runs, keyed by the canonical case hash (which includes the
-- fidelity): identical cases share one row.
CREATE TABLE results (
    case_hash  TEXT PRIMARY KEY NOT NULL,
    fidelity   TEXT NOT NULL,
    feasible   BOOLEAN NOT NULL,
    metrics    TEXT NOT NULL,          -- catapult::solver::Metrics JSON
    result     TEXT NOT NULL,          -- catapult::solver::RunResult JSON
    series     TEXT NOT NULL,          -- catapult::solver::Series JSON
    frames     TEXT,                   -- catapult::solver::FieldFrames JSON (axisymmetric)
    created_at BIGINT NOT NULL         -- ms since the Unix epoch
);

-- Field frames of a result, one row each.
CREATE TABLE result_frames (
    case_hash TEXT NOT NULL REFERENCES results (case_hash) ON DELETE CASCADE,
    idx       BIGINT NOT NULL,
    frame     TEXT NOT NULL,           -- catapult::solver::FieldFrame JSON
    PRIMARY KEY (case_hash, idx)
);

-- One job header for every kind (cases, studies): the queue, the life cycle and the lease.
CREATE TABLE jobs (
    id               TEXT PRIMARY KEY NOT NULL,
    seq              BIGINT GENERATED ALWAYS AS IDENTITY,
    kind             TEXT NOT NULL CHECK (kind IN ('case','study')),
    name             TEXT NOT NULL,
    document         TEXT NOT NULL,    -- the validated case or study, defaults filled
    status           TEXT NOT NULL CHECK (status IN ('queued','running','succeeded','failed','cancelled')),
    progress         DOUBLE PRECISION NOT NULL DEFAULT 0,
    error            TEXT,
    priority         BIGINT NOT NULL DEFAULT 0,   -- higher is claimed first
    created_at       BIGINT NOT NULL,  -- ms since the Unix epoch
    started_at       BIGINT,
    finished_at      BIGINT,
    lease_owner      TEXT,             -- the worker that holds it while running
    lease_expires_at BIGINT,           -- renewed by the owner's heartbeat
    attempts         BIGINT NOT NULL DEFAULT 0,
    crashes          BIGINT NOT NULL DEFAULT 0
);
CREATE INDEX jobs_by_claim ON jobs (kind, status, priority DESC, created_at, seq);
CREATE INDEX jobs_by_status ON jobs (status, kind);
CREATE INDEX jobs_by_kind_created ON jobs (kind, created_at);
-- The reaper's scan: running jobs by lease expiry.
CREATE INDEX jobs_by_lease ON jobs (lease_expires_at) WHERE status = 'running';

-- A case's own columns.
CREATE TABLE cases (
    id        TEXT PRIMARY KEY NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    case_hash TEXT NOT NULL,
    fidelity  TEXT NOT NULL
);
CREATE INDEX cases_by_hash ON cases (case_hash);

-- A study's own columns.
CREATE TABLE studies (
    id              TEXT PRIMARY KEY NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    method          TEXT NOT NULL,
    max_evaluations BIGINT NOT NULL,
    best            TEXT,              -- best feasible Evaluation JSON so far
    result          TEXT               -- catapult::optimise::StudyResult JSON
);

-- Every evaluation of a study, stored as it finishes.
CREATE TABLE evaluations (
    study_id   TEXT NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    idx        BIGINT NOT NULL,
    evaluation TEXT NOT NULL,          -- catapult::optimise::Evaluation JSON
    PRIMARY KEY (study_id, idx)
);
