-- The claim first fails the queued jobs abandoned too often (taken back `attempts` times,
-- or their process died under them `crashes` times). Only a job that went back to the
-- queue has either above 0: this partial index holds those few, so that pass no longer
-- scans every queued job of the kind on every claim (its cost grew with the queue).
CREATE INDEX jobs_requeued ON jobs (status, kind)
    WHERE status = 'queued' AND (attempts > 0 OR crashes > 0);
