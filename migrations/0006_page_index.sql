-- A page of jobs filtered by status (`GET /cases?status=…`) is newest first by
-- (created_at, rowid): with this index it reads its LIMIT rows and stops instead of
-- sorting every job of that status (the unfiltered page has `jobs_by_kind_created`,
-- which ends in the rowid as every SQLite index does).
CREATE INDEX jobs_by_kind_status_created ON jobs (kind, status, created_at);
