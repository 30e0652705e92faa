-- The SQLite migrations 1 to 3 as released (db/schema.cpp at cf55e18), before the schema
-- was written once for both backends: tests/db/schema_test.cpp checks that the one description
-- still makes exactly this schema on SQLite.

CREATE TABLE profiles (
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL UNIQUE CHECK (length(name) > 0),
  created_at_ms INTEGER NOT NULL,
  -- NULL until a version is activated; the composite key makes sure the active version is one
  -- of this profile's own.
  active_version_id INTEGER,
  FOREIGN KEY (id, active_version_id) REFERENCES profile_versions (profile_id, id)
);

-- Immutable: the triggers below refuse UPDATE and DELETE, so a measurement's profile version
-- is forever the one it was checked against.
CREATE TABLE profile_versions (
  id INTEGER PRIMARY KEY,
  profile_id INTEGER NOT NULL REFERENCES profiles (id),
  version INTEGER NOT NULL CHECK (version >= 1),  -- 1, 2, ... within the profile
  model TEXT NOT NULL CHECK (json_valid(model)),
  tests TEXT NOT NULL CHECK (json_valid(tests)),
  bands TEXT NOT NULL CHECK (json_valid(bands)),
  author TEXT NOT NULL,
  comment TEXT NOT NULL,
  created_at_ms INTEGER NOT NULL,
  UNIQUE (profile_id, version),
  UNIQUE (profile_id, id)
);
CREATE TRIGGER profile_versions_no_update BEFORE UPDATE ON profile_versions
BEGIN SELECT RAISE(ABORT, 'profile versions are immutable'); END;
CREATE TRIGGER profile_versions_no_delete BEFORE DELETE ON profile_versions
BEGIN SELECT RAISE(ABORT, 'profile versions are immutable'); END;

-- One row per measured unit and test. The trace is in measurement_channels.
CREATE TABLE measurements (
  id INTEGER PRIMARY KEY,
  serial TEXT NOT NULL,
  station TEXT NOT NULL,
  line TEXT NOT NULL,
  test TEXT NOT NULL,
  profile_version_id INTEGER NOT NULL REFERENCES profile_versions (id),
  measured_at_ms INTEGER NOT NULL,
  received_at_ms INTEGER NOT NULL,
  -- A station's retry of the same request carries the same key (NULL: none). NULLs are
  -- distinct in a UNIQUE constraint, so requests without a key never collide.
  idempotency_key TEXT,
  metadata TEXT NOT NULL CHECK (json_valid(metadata)),  -- the trace's [[key, value], ...]
  num_samples INTEGER NOT NULL CHECK (num_samples >= 0),
  UNIQUE (station, idempotency_key)
);
CREATE INDEX measurements_by_time ON measurements (measured_at_ms);
CREATE INDEX measurements_by_line_time ON measurements (line, measured_at_ms);
CREATE INDEX measurements_by_serial ON measurements (serial);

-- The trace losslessly: one row per channel in column order, the samples (SI) as IEEE-754
-- binary64 little-endian, 8 bytes each, bit for bit what the station sent after unit
-- conversion.
CREATE TABLE measurement_channels (
  measurement_id INTEGER NOT NULL REFERENCES measurements (id),
  position INTEGER NOT NULL CHECK (position >= 0),
  name TEXT NOT NULL,
  samples BLOB NOT NULL CHECK (length(samples) % 8 = 0),
  PRIMARY KEY (measurement_id, position),
  UNIQUE (measurement_id, name)
) WITHOUT ROWID;

-- The verdict of one measurement, with the first HTTP answer so a repeat returns it verbatim.
CREATE TABLE results (
  id INTEGER PRIMARY KEY,
  measurement_id INTEGER NOT NULL UNIQUE REFERENCES measurements (id),
  verdict TEXT NOT NULL CHECK (verdict IN ('pass', 'fail', 'invalid')),
  metrics TEXT NOT NULL CHECK (json_valid(metrics)),
  violations TEXT NOT NULL CHECK (json_valid(violations)),
  response TEXT NOT NULL CHECK (json_valid(response)),
  decided_at_ms INTEGER NOT NULL
);

-- API tokens: only the SHA-256 (hex) of the token is kept; the token is shown once.
CREATE TABLE tokens (
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL CHECK (length(name) > 0),
  role TEXT NOT NULL CHECK (role IN ('admin', 'engineer', 'station', 'viewer')),
  station TEXT,  -- a station token may post only as this station (NULL: any)
  sha256 TEXT NOT NULL UNIQUE CHECK (length(sha256) = 64),
  created_at_ms INTEGER NOT NULL,
  revoked_at_ms INTEGER
);
-- A name identifies one live token; a revoked token's name may be reused.
CREATE UNIQUE INDEX tokens_live_name ON tokens (name) WHERE revoked_at_ms IS NULL;

-- Who changed what and when (profiles, versions, activation, tokens). Append-only.
CREATE TABLE audit_log (
  id INTEGER PRIMARY KEY,
  at_ms INTEGER NOT NULL,
  actor TEXT NOT NULL,
  action TEXT NOT NULL,
  profile_id INTEGER REFERENCES profiles (id),
  details TEXT NOT NULL CHECK (json_valid(details))
);
CREATE INDEX audit_log_by_profile ON audit_log (profile_id, id);
CREATE TRIGGER audit_log_no_update BEFORE UPDATE ON audit_log
BEGIN SELECT RAISE(ABORT, 'the audit log is append-only'); END;
CREATE TRIGGER audit_log_no_delete BEFORE DELETE ON audit_log
BEGIN SELECT RAISE(ABORT, 'the audit log is append-only'); END;

-- next migration

ALTER TABLE profile_versions ADD COLUMN extra TEXT NOT NULL DEFAULT '{}'
  CHECK (json_valid(extra));
CREATE INDEX measurements_by_serial_test ON measurements (serial, test, id);

-- next migration

CREATE INDEX measurements_by_station_time ON measurements (station, measured_at_ms);
CREATE INDEX measurements_by_test_time ON measurements (test, measured_at_ms);
CREATE INDEX measurements_by_version_time ON measurements (profile_version_id, measured_at_ms);
CREATE INDEX measurements_by_serial_time ON measurements (serial, measured_at_ms);
CREATE INDEX results_by_measurement_verdict ON results (measurement_id, verdict);
