-- A page of jobs (`GET /cases`, `GET /studies`) is newest first by (created_at, seq):
-- with an index in exactly that order, the page reads its LIMIT rows and stops, whatever
-- the planner believes of the table's size. (kind, created_at) alone made it sort every
-- job of the kind that shares a millisecond with the page's rows, and a filtered page
-- (`?status=`) sort every job of that status.
CREATE INDEX jobs_by_kind_created_seq ON jobs (kind, created_at, seq);
CREATE INDEX jobs_by_kind_status_created_seq ON jobs (kind, status, created_at, seq);
DROP INDEX jobs_by_kind_created;
