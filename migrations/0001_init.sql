-- Results of finished runs, keyed by the canonical case hash (which includes the
-- fidelity): identical cases share one row.
CREATE TABLE results (
    case_hash  TEXT PRIMARY KEY NOT NULL,
    fidelity   TEXT NOT NULL,
    feasible   INTEGER NOT NULL,
    metrics    TEXT NOT NULL,          -- catapult::solver::Metrics JSON
    result     TEXT NOT NULL,          -- catapult::solver::RunResult JSON
    series     TEXT NOT NULL,          -- catapult::solver::Series JSON
    frames     TEXT,                   -- catapult::solver::FieldFrames JSON (axisymmetric)
    created_at INTEGER NOT NULL        -- ms since the Unix epoch
);

-- Submitted cases; each is also a job of the queue.
CREATE TABLE cases (
    id          TEXT PRIMARY KEY NOT NULL,
    name        TEXT NOT NULL,
    case_hash   TEXT NOT NULL,
    fidelity    TEXT NOT NULL,
    document    TEXT NOT NULL,         -- the validated case, defaults filled
    status      TEXT NOT NULL CHECK (status IN ('queued','running','succeeded','failed','cancelled')),
    progress    REAL NOT NULL DEFAULT 0,
    error       TEXT,
    created_at  INTEGER NOT NULL,
    started_at  INTEGER,
    finished_at INTEGER,
    lease_owner TEXT,
    lease_until INTEGER,
    attempts    INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX cases_by_status ON cases (status);
CREATE INDEX cases_by_hash ON cases (case_hash);

-- Optimisation studies; each is also a job of the queue.
CREATE TABLE studies (
    id              TEXT PRIMARY KEY NOT NULL,
    name            TEXT NOT NULL,
    method          TEXT NOT NULL,
    max_evaluations INTEGER NOT NULL,
    document        TEXT NOT NULL,     -- the validated study
    status          TEXT NOT NULL CHECK (status IN ('queued','running','succeeded','failed','cancelled')),
    progress        REAL NOT NULL DEFAULT 0,
    error           TEXT,
    best            TEXT,              -- best feasible Evaluation JSON so far
    result          TEXT,              -- catapult::optimise::StudyResult JSON
    created_at      INTEGER NOT NULL,
    started_at      INTEGER,
    finished_at     INTEGER,
    lease_owner     TEXT,
    lease_until     INTEGER,
    attempts        INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX studies_by_status ON studies (status);

-- Every evaluation of a study, stored as it finishes.
CREATE TABLE evaluations (
    study_id   TEXT NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    idx        INTEGER NOT NULL,
    evaluation TEXT NOT NULL,          -- catapult::optimise::Evaluation JSON
    PRIMARY KEY (study_id, idx)
);
