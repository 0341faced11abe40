-- meshmend job queue (PostgreSQL). The same columns and types as the SQLite store: times are
-- Unix milliseconds (BIGINT), ids are UUIDv7 text, JSON is text, so one set of statements
-- serves both databases.
CREATE TABLE jobs (
    id                  TEXT PRIMARY KEY,
    state               TEXT NOT NULL,                 -- queued|running|succeeded|failed|canceled
    stage               TEXT,                          -- pipeline stage while running
    progress            DOUBLE PRECISION NOT NULL DEFAULT 0,
    attempt             BIGINT NOT NULL DEFAULT 0,     -- incremented by each claim; fences writes
    max_attempts        BIGINT NOT NULL,
    run_at              BIGINT NOT NULL,               -- not claimed before (retry backoff)
    lease_owner         TEXT,                          -- worker that holds the lease
    lease_expires_at    BIGINT,                        -- running jobs only
    cancel_requested_at BIGINT,
    params              TEXT NOT NULL,                 -- validated FillParams JSON
    input_key           TEXT NOT NULL,                 -- blob key of the upload
    input_name          TEXT,                          -- client's file name
    input_format        TEXT NOT NULL,                 -- ply|obj|stl|off
    input_bytes         BIGINT NOT NULL,
    input_summary       TEXT,                          -- JSON: counts and boundary loops
    report              TEXT,                          -- JSON FillReport
    stage_seconds       TEXT,                          -- JSON: wall time per stage
    result_key          TEXT,                          -- per attempt: jobs/{id}/result-{attempt}.{ext}
    result_format       TEXT,
    result_bytes        BIGINT,
    error               TEXT,                          -- JSON RFC 9457 problem
    created_at          BIGINT NOT NULL,
    updated_at          BIGINT NOT NULL,
    started_at          BIGINT,
    finished_at         BIGINT,
    expires_at          BIGINT,                        -- files deleted after this
    purged_at           BIGINT,                        -- when the files were deleted
    owner               TEXT NOT NULL DEFAULT 'anonymous', -- API key name that created the job
    idempotency_key     TEXT,                          -- client's Idempotency-Key
    request_fingerprint TEXT                           -- sha256 of params + mesh
);

CREATE INDEX jobs_ready ON jobs (run_at, id) WHERE state = 'queued';
CREATE INDEX jobs_leases ON jobs (lease_expires_at) WHERE state = 'running';
CREATE INDEX jobs_expiry ON jobs (expires_at) WHERE expires_at IS NOT NULL AND purged_at IS NULL;
CREATE INDEX jobs_state_id ON jobs (state, id);
CREATE UNIQUE INDEX jobs_idempotency ON jobs (owner, idempotency_key) WHERE idempotency_key IS NOT NULL;
CREATE INDEX jobs_owner_state_id ON jobs (owner, state, id);
