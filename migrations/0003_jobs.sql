-- One job header for every kind (cases, studies): the queue, the life cycle and the
-- lease live here once; `cases` and `studies` keep only what is their own, keyed by the
-- job's id. A claim takes the best queued job of a kind (priority, then age) and leases
-- it to one owner until `lease_expires_at`; every write that ends a job checks the owner.
CREATE TABLE jobs (
    id               TEXT PRIMARY KEY NOT NULL,
    kind             TEXT NOT NULL CHECK (kind IN ('case','study')),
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
    crashes          INTEGER NOT NULL DEFAULT 0
);
-- The claim's order (priority, then arrival), the counts by status, and a kind's list
-- (newest first) and its records of the last hour: each an index walk, never a sort.
CREATE INDEX jobs_by_claim ON jobs (kind, status, priority DESC, created_at);
CREATE INDEX jobs_by_status ON jobs (status, kind);
CREATE INDEX jobs_by_kind_created ON jobs (kind, created_at);

-- The headers move, in each kind's order of arrival.
INSERT INTO jobs (id, kind, name, document, status, progress, error, created_at,
                  started_at, finished_at, lease_owner, lease_expires_at, attempts, crashes)
SELECT id, 'case', name, document, status, progress, error, created_at,
       started_at, finished_at, lease_owner, lease_until, attempts, crashes
FROM cases ORDER BY rowid;
INSERT INTO jobs (id, kind, name, document, status, progress, error, created_at,
                  started_at, finished_at, lease_owner, lease_expires_at, attempts, crashes)
SELECT id, 'study', name, document, status, progress, error, created_at,
       started_at, finished_at, lease_owner, lease_until, attempts, crashes
FROM studies ORDER BY rowid;

-- What moved leaves the payload tables.
DROP INDEX cases_by_status;
DROP INDEX cases_by_created;
DROP INDEX studies_by_status;
DROP INDEX studies_by_created;
ALTER TABLE cases DROP COLUMN name;
ALTER TABLE cases DROP COLUMN document;
ALTER TABLE cases DROP COLUMN status;
ALTER TABLE cases DROP COLUMN progress;
ALTER TABLE cases DROP COLUMN error;
ALTER TABLE cases DROP COLUMN created_at;
ALTER TABLE cases DROP COLUMN started_at;
ALTER TABLE cases DROP COLUMN finished_at;
ALTER TABLE cases DROP COLUMN lease_owner;
ALTER TABLE cases DROP COLUMN lease_until;
ALTER TABLE cases DROP COLUMN attempts;
ALTER TABLE cases DROP COLUMN crashes;
ALTER TABLE studies DROP COLUMN name;
ALTER TABLE studies DROP COLUMN document;
ALTER TABLE studies DROP COLUMN status;
ALTER TABLE studies DROP COLUMN progress;
ALTER TABLE studies DROP COLUMN error;
ALTER TABLE studies DROP COLUMN created_at;
ALTER TABLE studies DROP COLUMN started_at;
ALTER TABLE studies DROP COLUMN finished_at;
ALTER TABLE studies DROP COLUMN lease_owner;
ALTER TABLE studies DROP COLUMN lease_until;
ALTER TABLE studies DROP COLUMN attempts;
ALTER TABLE studies DROP COLUMN crashes;
