openapi: 3.0.3
info:
  title: epsqc HTTP API
  version: 0.1.0
  description: |
    The HTTP API of `epsqc serve`, the end-of-line quality checker for electric power steering
    units. A station POSTs each unit's measured trace and gets the verdict against the active
    profile's tolerance bands; engineers manage profiles (immutable versions) and run the model
    lab on stored measurements; admins manage tokens. The guide with examples is
    `docs/http-api.md`; this file is kept to the route tables in `server/api/routes_*.cpp`.

    **Authentication.** Every `/api/v1/...` route except `GET /api/v1` needs
    `Authorization: Bearer TOKEN` (tokens come from `epsqc token create` or `POST /api/v1/tokens`).
    Roles are ordered `viewer < station < engineer < admin`; a route needs the role named in its
    description *or higher* (the `x-epsqc-role` extension says the same, machine-readably).
    `GET /healthz`, `GET /metrics`, `GET /api/v1` and `/login` are public.

    **Errors.** Every error is JSON, `{"error": {"code", "message", "field"}}`, where `code` is a
    stable word (listed per status below and in docs/http-api.md), `message` a sentence for a
    person and `field` the JSON field, query parameter, header or CSV location at fault (or
    null). Answers every route can give: `400 malformed_query` (a bad percent escape in the query
    string), `400 malformed_http` (not HTTP/1.1), `413 body_too_large` (the body exceeds
    `body_limit`, 32 MiB by default; the connection is closed; see PayloadTooLarge for the
    Content-Length case), `500 internal` (a bug or the
    database failing; the daemon logs the cause). A path no route knows answers
    `404 not_found`; a known path with another method answers `405 method_not_allowed` with an
    `Allow` header.

    **Not in this build.** The shift report of shared/interface.md
    (`GET /api/v1/reports/shift`, the page `/reports/shift`) is not wired yet
    (`server/api/routes_reports.cpp` is empty): those paths answer 404.
servers:
  - url: http://127.0.0.1:8080
    description: the default `epsqc serve --listen`
tags:
  - name: operations
    description: health, metrics, the route list, browser log-in
  - name: measurements
    description: station submissions, stored measurements and units
  - name: profiles
    description: benchmark profiles and their immutable versions
  - name: lab
    description: the model lab (compare, diagnose, fit) as background jobs
  - name: tokens
    description: API tokens (admin)

security:
  - bearerAuth: []

paths:
  /healthz:
    get:
      tags: [operations]
      operationId: health
      summary: Readiness
      description: |
        Public. 200 once the database answers a query on a pooled connection. A database that
        fails answers `500 internal` (not 503).
      security: []
      x-epsqc-role: none
      responses:
        '200':
          description: ready
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Health'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '500': {$ref: '#/components/responses/Internal'}

  /metrics:
    get:
      tags: [operations]
      operationId: metrics
      summary: Prometheus metrics
      description: |
        Public. Prometheus text exposition format 0.0.4: `epsqc_http_requests_total{route,status}`,
        `epsqc_http_request_duration_seconds{route}` (histogram), `epsqc_verdicts_total{verdict}`,
        `epsqc_db_duration_seconds{operation}` (histogram: `authenticate`,
        `record_measurement`), `epsqc_benchmark_prepare_seconds` (histogram),
        `epsqc_benchmark_cache_hits_total`, `epsqc_lab_jobs_total{state}`.
      security: []
      x-epsqc-role: none
      responses:
        '200':
          description: the metrics
          content:
            text/plain:
              schema: {type: string}
              example: |
                # TYPE epsqc_verdicts_total counter
                epsqc_verdicts_total{verdict="pass"} 12
        '400': {$ref: '#/components/responses/BadRequest'}

  /api/v1:
    get:
      tags: [operations]
      operationId: listRoutes
      summary: The routes and the roles they need
      security: []
      x-epsqc-role: none
      responses:
        '200':
          description: every route of the route tables
          content:
            application/json:
              schema: {$ref: '#/components/schemas/RouteList'}
        '400': {$ref: '#/components/responses/BadRequest'}

  /login:
    get:
      tags: [operations]
      operationId: loginPage
      summary: Log-in page for browsers
      description: |
        Public. An HTML form where a person pastes a token; it posts to `POST /login`. Pages
        (routes marked as pages) accept the token from the `epsqc_token` cookie this sets, since a
        browser cannot send a Bearer header on a link. This build serves no page route yet.
      security: []
      x-epsqc-role: none
      parameters:
        - name: next
          in: query
          description: the local path to go to after logging in (default `/reports/shift`);
            anything not starting with a single `/` is replaced by the default
          schema: {type: string, example: /reports/shift}
      responses:
        '200':
          description: the form
          content:
            text/html:
              schema: {type: string}
        '400': {$ref: '#/components/responses/BadRequest'}
    post:
      tags: [operations]
      operationId: login
      summary: Log in (sets the epsqc_token cookie)
      security: []
      x-epsqc-role: none
      requestBody:
        required: true
        content:
          application/x-www-form-urlencoded:
            schema:
              type: object
              required: [token]
              properties:
                token: {type: string, description: the API token}
                next: {type: string, description: local path to redirect to}
      responses:
        '303':
          description: |
            Logged in: `Set-Cookie: epsqc_token=TOKEN; Path=/; HttpOnly; SameSite=Strict` and a
            redirect to `next`.
          headers:
            Location: {schema: {type: string}}
            Set-Cookie: {schema: {type: string}}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401':
          description: '`unauthorized` (field `token`): the token is unknown or revoked'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '413': {$ref: '#/components/responses/PayloadTooLarge'}

  /api/v1/measurements:
    post:
      tags: [measurements]
      operationId: submitMeasurement
      summary: Submit a unit's trace; answers the verdict
      description: |
        Role: **station** or higher. Checks the trace against the bands of the named profile's
        *active* version and test, stores the measurement and its result in one SQLite
        transaction (synchronous=FULL: the answer is sent only after the commit is on disk), and
        answers the verdict. A station token bound to a station (`epsqc token create --station`)
        may submit only for that station.

        **Idempotency.** With an `idempotency_key` (unique per station) a retry of the same
        submission answers `200` with the *first* answer and stores nothing; the same key with a
        different serial, test or samples is `409 idempotency_conflict`.

        **Retests.** Every submission is stored; `attempt` counts the submissions of this serial
        and test so far (1 for the first), `retest` is `attempt > 1`.

        The body is JSON (shared/interface.md) or the trace CSV of interface.md with the same
        keys as `# key: value` lines (`# serial:`, `# station:`, `# profile:`, `# test:`,
        optional `# line:`, `# measured_at:`, `# idempotency_key:`). A missing Content-Type is
        read as JSON.
      x-epsqc-role: station
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/Submission'}
          text/csv:
            schema:
              type: string
              description: the trace CSV with metadata lines; units in the header
            example: |
              # test: pulse
              # serial: EPS-2026-000123
              # station: L1-EOL-03
              # profile: sp-eps-paper
              t[s],T_in[N*m],T_tb[N*m],theta_sw[rad]
              0,0,0,0
              0.001,0,0.0001,0.0003
      responses:
        '201':
          description: checked and stored
          headers:
            Location:
              description: /api/v1/measurements/{id}
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Verdict'}
        '200':
          description: a repeated idempotency_key with the same submission; the first answer
          headers:
            Location: {schema: {type: string}}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Verdict'}
        '400':
          description: |
            `malformed_json` (field `body`): the body is not JSON or not an object;
            `malformed_query`.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403':
          description: |
            `forbidden`: the role is below station; `wrong_station` (field `station`): the token
            is bound to another station.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '404':
          description: |
            `unknown_profile` (field `profile`); `unknown_test` (field `test`: the active version
            has no such test; the message lists its tests).
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '409':
          description: |
            `no_active_version` (field `profile`): the profile has no active version;
            `idempotency_conflict` (field `idempotency_key`): the key was used for another
            measurement of this station.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '413': {$ref: '#/components/responses/PayloadTooLarge'}
        '415':
          description: '`unsupported_media_type` (field `Content-Type`): not application/json or text/csv'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '422':
          description: |
            `invalid_trace`: a well-formed body with an invalid trace or field; `field` names it
            (`serial`, `measured_at`, `channels.T_tb`, `channels.t[17]`, `units.theta_sw`) or, for
            CSV, the location (`line 5, column 3 (T_tb)`, or `# serial`). Covers a missing
            or non-string field, an identifier over 128 characters or with control characters,
            ragged channels, a non-number or non-finite sample, t not strictly increasing, an
            unknown channel or unit, and any CSV problem (including one that does not parse).
            `invalid_input`: the check refused the trace (e.g. a channel the test needs is
            missing, too few samples); `numerical_failure`: the benchmark simulation diverged.
            A station that did not apply the test's excitation is not an error: it is the verdict
            `invalid` (201).
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}
    get:
      tags: [measurements]
      operationId: listMeasurements
      summary: List measurements
      description: |
        Role: **viewer** or higher. Filters combine with AND. Ordered by `measured_at`, then id,
        **oldest first**; `limit` (default 1000, at most 100000, larger values are clamped)
        keeps the first rows of that order.
      x-epsqc-role: viewer
      parameters:
        - {name: serial, in: query, schema: {type: string}}
        - {name: line, in: query, schema: {type: string}}
        - {name: station, in: query, schema: {type: string}}
        - {name: test, in: query, schema: {type: string}}
        - {name: profile, in: query, schema: {type: string}}
        - name: from
          in: query
          description: measured at or after (ISO-8601 with a zone)
          schema: {type: string, format: date-time}
        - name: to
          in: query
          description: measured before (ISO-8601 with a zone)
          schema: {type: string, format: date-time}
        - name: limit
          in: query
          schema: {type: integer, minimum: 1, maximum: 100000, default: 1000}
      responses:
        '200':
          description: the measurements
          content:
            application/json:
              schema:
                type: object
                required: [measurements, count, limit]
                properties:
                  measurements:
                    type: array
                    items: {$ref: '#/components/schemas/MeasurementRow'}
                  count: {type: integer}
                  limit: {type: integer}
        '400':
          description: '`bad_parameter` (field `from`, `to` or `limit`); `malformed_query`'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/measurements/{id}:
    get:
      tags: [measurements]
      operationId: getMeasurement
      summary: One measurement with its result
      description: Role **viewer** or higher. `?trace=1` adds the samples (SI units).
      x-epsqc-role: viewer
      parameters:
        - $ref: '#/components/parameters/IdPath'
        - name: trace
          in: query
          description: anything but `0` includes the channels
          schema: {type: string, enum: ['0', '1']}
      responses:
        '200':
          description: the measurement
          content:
            application/json:
              schema: {$ref: '#/components/schemas/MeasurementDetail'}
        '400':
          description: '`bad_parameter` (field `id`): not a positive integer; `malformed_query`'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404':
          description: '`unknown_measurement` (field `id`)'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/units/{serial}:
    get:
      tags: [measurements]
      operationId: getUnit
      summary: Every result of one unit, retests counted
      description: |
        Role **viewer** or higher. `verdict` is `pass` when the last result of every test this
        unit was measured on passed, else `not_passed` (tests never measured are not
        considered). At most the 10000 oldest measurements are read.
      x-epsqc-role: viewer
      parameters:
        - name: serial
          in: path
          required: true
          schema: {type: string}
      responses:
        '200':
          description: the unit
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Unit'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404':
          description: '`unknown_unit` (field `serial`): no measurement of this serial'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/profiles:
    get:
      tags: [profiles]
      operationId: listProfiles
      summary: List profiles
      description: Role **viewer** or higher.
      x-epsqc-role: viewer
      responses:
        '200':
          description: the profiles, by name
          content:
            application/json:
              schema:
                type: object
                required: [profiles]
                properties:
                  profiles:
                    type: array
                    items: {$ref: '#/components/schemas/ProfileSummary'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '500': {$ref: '#/components/responses/Internal'}
    post:
      tags: [profiles]
      operationId: importProfile
      summary: Import a document as a new profile (version 1)
      description: |
        Role **engineer** or higher. The document is validated as the daemon will run it (model,
        parameters, effects, tests, bands). Profile and version 1 are created together.
      x-epsqc-role: engineer
      parameters:
        - $ref: '#/components/parameters/Activate'
        - $ref: '#/components/parameters/Comment'
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/ProfileDocument'}
      responses:
        '201':
          description: created
          headers:
            Location:
              description: /api/v1/profiles/{name}/versions/1
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/VersionCreated'}
        '400': {$ref: '#/components/responses/MalformedJson'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '409':
          description: '`profile_exists` (field `name`); `conflict` (created concurrently)'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '413': {$ref: '#/components/responses/PayloadTooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '422': {$ref: '#/components/responses/InvalidProfile'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/profiles/{name}:
    get:
      tags: [profiles]
      operationId: getProfile
      summary: A profile and its versions
      description: Role **viewer** or higher.
      x-epsqc-role: viewer
      parameters:
        - $ref: '#/components/parameters/ProfileName'
      responses:
        '200':
          description: the profile
          content:
            application/json:
              schema:
                allOf:
                  - $ref: '#/components/schemas/ProfileSummary'
                  - type: object
                    required: [versions]
                    properties:
                      versions:
                        type: array
                        items: {$ref: '#/components/schemas/ProfileVersion'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/UnknownProfile'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/profiles/{name}/versions:
    post:
      tags: [profiles]
      operationId: addProfileVersion
      summary: Add a version from a document
      description: |
        Role **engineer** or higher. Versions are immutable; a new one gets the next number. The
        document's `name`, if present, must be the profile's.
      x-epsqc-role: engineer
      parameters:
        - $ref: '#/components/parameters/ProfileName'
        - $ref: '#/components/parameters/Activate'
        - $ref: '#/components/parameters/Comment'
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/ProfileDocument'}
      responses:
        '201':
          description: created
          headers:
            Location:
              description: /api/v1/profiles/{name}/versions/{version}
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/VersionCreated'}
        '400': {$ref: '#/components/responses/MalformedJson'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/UnknownProfile'}
        '413': {$ref: '#/components/responses/PayloadTooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '422': {$ref: '#/components/responses/InvalidProfile'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/profiles/{name}/versions/{version}:
    get:
      tags: [profiles]
      operationId: exportProfileVersion
      summary: Export one version's document
      description: |
        Role **viewer** or higher. The document as imported (keys the daemon does not interpret,
        such as `history`, are kept), so an export can be imported again.
      x-epsqc-role: viewer
      parameters:
        - $ref: '#/components/parameters/ProfileName'
        - name: version
          in: path
          required: true
          schema: {type: integer, minimum: 1, maximum: 1000000}
        - $ref: '#/components/parameters/Download'
      responses:
        '200':
          description: the document
          headers:
            X-Profile-Version: {schema: {type: integer}}
            Content-Disposition:
              description: with `?download=1`, `attachment; filename="NAME-vN.json"`
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/ProfileDocument'}
        '400':
          description: '`bad_parameter` (field `version`); `malformed_query`'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404':
          description: '`unknown_profile` (field `name`); `unknown_version` (field `version`)'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/profiles/{name}/active:
    get:
      tags: [profiles]
      operationId: exportActiveVersion
      summary: The active version's document
      description: Role **viewer** or higher.
      x-epsqc-role: viewer
      parameters:
        - $ref: '#/components/parameters/ProfileName'
        - $ref: '#/components/parameters/Download'
      responses:
        '200':
          description: the document
          headers:
            X-Profile-Version: {schema: {type: integer}}
            Content-Disposition: {schema: {type: string}}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/ProfileDocument'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404':
          description: |
            `unknown_profile` (field `name`); `no_active_version` (field `name`; note that
            `POST /api/v1/measurements` and `POST /api/v1/lab/jobs` answer the same code with 409)
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/profiles/{name}/activate:
    post:
      tags: [profiles]
      operationId: activateVersion
      summary: Activate a version
      description: |
        Role **engineer** or higher. Submissions from now on are checked against this version;
        stored results keep the version they were checked with. Audited.
      x-epsqc-role: engineer
      parameters:
        - $ref: '#/components/parameters/ProfileName'
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [version]
              properties:
                version: {type: integer, minimum: 1}
      responses:
        '200':
          description: activated
          content:
            application/json:
              schema: {$ref: '#/components/schemas/ProfileSummary'}
        '400': {$ref: '#/components/responses/MalformedJson'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404':
          description: '`unknown_profile` (field `name`); `unknown_version` (field `version`)'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '413': {$ref: '#/components/responses/PayloadTooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '422':
          description: '`invalid_input` (field `version`): an integer is required'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/profiles/{name}/diff:
    get:
      tags: [profiles]
      operationId: diffVersions
      summary: What changed between two versions
      description: Role **viewer** or higher.
      x-epsqc-role: viewer
      parameters:
        - $ref: '#/components/parameters/ProfileName'
        - {name: from, in: query, required: true, schema: {type: integer, minimum: 1}}
        - {name: to, in: query, required: true, schema: {type: integer, minimum: 1}}
      responses:
        '200':
          description: the changes
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Diff'}
        '400':
          description: |
            `missing_parameter` (field `from` or `to`); `bad_parameter` (not a version number);
            `malformed_query`
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404':
          description: '`unknown_profile` (field `name`); `unknown_version` (field `from` or `to`)'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/profiles/{name}/audit:
    get:
      tags: [profiles]
      operationId: profileAudit
      summary: Who changed what, when
      description: Role **viewer** or higher. Oldest first.
      x-epsqc-role: viewer
      parameters:
        - $ref: '#/components/parameters/ProfileName'
      responses:
        '200':
          description: the audit log of the profile
          content:
            application/json:
              schema:
                type: object
                required: [profile, audit]
                properties:
                  profile: {type: string}
                  audit:
                    type: array
                    items:
                      type: object
                      required: [at, actor, action, details]
                      properties:
                        at: {type: string, format: date-time}
                        actor: {type: string, description: the token's name}
                        action:
                          type: string
                          example: profile.activate
                          description: profile.create, profile.version.add, profile.activate
                        details: {type: object, additionalProperties: true}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/UnknownProfile'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/profiles/{name}/reevaluate:
    post:
      tags: [profiles]
      operationId: reevaluate
      summary: Re-check stored measurements against a draft
      description: |
        Role **engineer** or higher. Re-checks the stored measurements of this profile (any
        version), optionally filtered, against a stored version that need not be active or a
        document not stored at all, and tells how the verdicts would change. Nothing is stored.
        Runs inside the request (about as long as that many submissions): at most 5000
        measurements.
      x-epsqc-role: engineer
      parameters:
        - $ref: '#/components/parameters/ProfileName'
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/ReevaluateRequest'}
      responses:
        '200':
          description: the comparison
          content:
            application/json:
              schema: {$ref: '#/components/schemas/ReevaluateResult'}
        '400': {$ref: '#/components/responses/MalformedJson'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404':
          description: '`unknown_profile` (field `name`); `unknown_version` (field `version`)'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '413': {$ref: '#/components/responses/PayloadTooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '422':
          description: |
            `invalid_input`: the body is not an object, names neither `version` nor `document`,
            or `from`/`to` is not an ISO-8601 time with a zone; `invalid_profile` or
            `invalid_input`: the draft document does not validate; `too_many_measurements`
            (field `from`): more than 5000 match; `numerical_failure`.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/lab/jobs:
    post:
      tags: [lab]
      operationId: submitLabJob
      summary: Start a compare, diagnose or fit job
      description: |
        Role **engineer** or higher. Runs the model lab (docs/model-lab.md) on stored
        measurements of one profile, in the background (`lab_workers` threads). The measurements
        are read and checked against the job's profile version when it is submitted. Jobs live
        in the daemon's memory: a restart forgets them (queued ones are cancelled on SIGTERM, the
        running one finishes).
      x-epsqc-role: engineer
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/LabJobRequest'}
      responses:
        '202':
          description: queued
          headers:
            Location:
              description: /api/v1/lab/jobs/{id}
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/LabJob'}
        '400': {$ref: '#/components/responses/MalformedJson'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404':
          description: |
            `unknown_profile` (field `profile`); `unknown_version` (field `version`);
            `unknown_measurement` (field `measurement_ids` or `serials`)
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '409':
          description: '`no_active_version` (field `version`): no version given and none active'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '413': {$ref: '#/components/responses/PayloadTooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '422':
          description: |
            `invalid_input`: `kind`, `profile`, `version`, `measurement_ids`, `serials`, `free`
            or `parameters` is missing or malformed; more than 50 measurements; a free parameter
            the model does not have; a stored trace the version cannot check.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}
        '503':
          description: '`stopping`: the daemon is shutting down'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
    get:
      tags: [lab]
      operationId: listLabJobs
      summary: All jobs, newest first (without results)
      description: Role **engineer** or higher.
      x-epsqc-role: engineer
      responses:
        '200':
          description: the jobs
          content:
            application/json:
              schema:
                type: object
                required: [jobs]
                properties:
                  jobs:
                    type: array
                    items: {$ref: '#/components/schemas/LabJob'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/lab/jobs/{id}:
    get:
      tags: [lab]
      operationId: getLabJob
      summary: A job's state, progress and (when done) its result
      description: Role **engineer** or higher.
      x-epsqc-role: engineer
      parameters:
        - $ref: '#/components/parameters/IdPath'
      responses:
        '200':
          description: the job
          content:
            application/json:
              schema: {$ref: '#/components/schemas/LabJob'}
        '400':
          description: '`bad_parameter` (field `id`); `malformed_query`'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/UnknownJob'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/lab/jobs/{id}/apply:
    post:
      tags: [lab]
      operationId: applyLabJob
      summary: Apply a job's result as a new profile version
      description: |
        Role **engineer** or higher. A finished diagnose job adds its candidate (default the
        best, 0) to the model; a finished fit job sets the fitted values. Either way the change
        and its error before and after are recorded in the document's `history`, and a new
        version is stored (and activated with `"activate": true`). A job applies once. The body
        may be empty.
      x-epsqc-role: engineer
      parameters:
        - $ref: '#/components/parameters/IdPath'
      requestBody:
        required: false
        content:
          application/json:
            schema:
              type: object
              properties:
                candidate: {type: integer, minimum: 0, default: 0, description: diagnose only}
                activate: {type: boolean, default: false}
                force:
                  type: boolean
                  default: false
                  description: apply a diagnose candidate that does not improve the model decisively
      responses:
        '201':
          description: the new version
          headers:
            Location:
              description: /api/v1/profiles/{name}/versions/{version}
              schema: {type: string}
          content:
            application/json:
              schema:
                type: object
                required: [profile, version, active, change]
                properties:
                  profile: {type: string}
                  version: {type: integer}
                  active: {type: boolean}
                  change: {type: string, example: 'add rack_backlash (b = 0.0087 m)'}
        '400':
          description: '`bad_parameter` (field `id`); `malformed_json`; `malformed_query`'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/UnknownJob'}
        '409':
          description: |
            `job_not_done` (queued, running, failed or cancelled); `nothing_to_apply` (a compare
            job); `already_applied`
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '413': {$ref: '#/components/responses/PayloadTooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '422':
          description: |
            `invalid_input` (field `candidate` or `body`): no such candidate, or the body is not
            an object; `not_decisive` (field `candidate`): pass `"force": true` to apply it anyway
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/tokens:
    get:
      tags: [tokens]
      operationId: listTokens
      summary: List tokens (never their secrets)
      description: Role **admin**.
      x-epsqc-role: admin
      responses:
        '200':
          description: every token, live and revoked
          content:
            application/json:
              schema:
                type: object
                required: [tokens]
                properties:
                  tokens:
                    type: array
                    items: {$ref: '#/components/schemas/Token'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '500': {$ref: '#/components/responses/Internal'}
    post:
      tags: [tokens]
      operationId: createToken
      summary: Create a token (shown once)
      description: Role **admin**. Audited (`token.create`).
      x-epsqc-role: admin
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [name, role]
              properties:
                name: {type: string, minLength: 1, description: unique among live tokens}
                role: {type: string, enum: [admin, engineer, station, viewer]}
                station:
                  type: string
                  nullable: true
                  description: only for a station token; binds it to one station
      responses:
        '201':
          description: created; the token is in this answer only (the database keeps its SHA-256)
          content:
            application/json:
              schema:
                type: object
                required: [id, token, note]
                properties:
                  id: {type: integer}
                  token: {type: string, description: 64 hex digits}
                  note: {type: string}
        '400': {$ref: '#/components/responses/MalformedJson'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '409':
          description: '`conflict`: a live token of that name exists'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '413': {$ref: '#/components/responses/PayloadTooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '422':
          description: '`invalid_input` (field `name`, `role` or `station`)'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/tokens/{id}:
    delete:
      tags: [tokens]
      operationId: revokeToken
      summary: Revoke a token
      description: Role **admin**. Audited (`token.revoke`). Effective for the next request.
      x-epsqc-role: admin
      parameters:
        - $ref: '#/components/parameters/IdPath'
      responses:
        '200':
          description: revoked
          content:
            application/json:
              schema:
                type: object
                required: [id, revoked]
                properties:
                  id: {type: integer}
                  revoked: {type: boolean, enum: [true]}
        '400':
          description: '`bad_parameter` (field `id`); `malformed_query`'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404':
          description: '`not_found`: no live token with that id'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}

components:
  securitySchemes:
    bearerAuth:
      type: http
      scheme: bearer
      description: |
        `Authorization: Bearer TOKEN`: 64 hex digits from `epsqc token create` or
        `POST /api/v1/tokens`. Roles viewer < station < engineer < admin.
    cookieAuth:
      type: apiKey
      in: cookie
      name: epsqc_token
      description: |
        Set by `POST /login`; accepted instead of the Bearer header on page routes only (none
        in this build). A page route without a token answers 401 with an HTML page that
        redirects to /login.

  parameters:
    IdPath:
      name: id
      in: path
      required: true
      schema: {type: integer, minimum: 1}
    ProfileName:
      name: name
      in: path
      required: true
      description: letters, digits, '-', '_' and '.'
      schema: {type: string, example: sp-eps-paper}
    Activate:
      name: activate
      in: query
      description: anything but `0` or `false` activates the new version
      schema: {type: string, example: '1'}
    Comment:
      name: comment
      in: query
      description: stored with the version (shown in its listing)
      schema: {type: string}
    Download:
      name: download
      in: query
      description: anything but `0` or `false` adds Content-Disposition (a file to save)
      schema: {type: string, example: '1'}

  responses:
    BadRequest:
      description: '`malformed_query`: a malformed percent escape in the query string'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    MalformedJson:
      description: '`malformed_json` (field `body`): the body is not valid JSON; `malformed_query`'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    Unauthorized:
      description: |
        `unauthorized` (field `Authorization`): no Bearer token, or it is unknown or revoked.
        Has `WWW-Authenticate: Bearer realm="epsqc"`.
      headers:
        WWW-Authenticate: {schema: {type: string}}
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    Forbidden:
      description: '`forbidden`: the token''s role is below the one the route needs'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    UnknownProfile:
      description: '`unknown_profile` (field `name`)'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    UnknownJob:
      description: '`unknown_job` (field `id`): no such job (jobs are forgotten on restart)'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    PayloadTooLarge:
      description: |
        `body_too_large` (field `body`): larger than `body_limit`; the connection is closed
        after the answer. In this build only a chunked body gets it: a `Content-Length` over
        the limit is answered `400 malformed_http` ("body limit exceeded").
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    UnsupportedMediaType:
      description: '`unsupported_media_type` (field `Content-Type`): the route takes application/json'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    InvalidProfile:
      description: |
        `invalid_profile` (field `name` or `body`): not an object, no or a wrong name, a name with
        other characters than letters, digits, '-', '_', '.'; `invalid_input` (field naming the
        key, e.g. `model.parameters.J_sw`): the document does not parse as a profile
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    Internal:
      description: '`internal`: a bug or the database failing; the daemon logs the cause'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}

  schemas:
    Error:
      type: object
      required: [error]
      properties:
        error:
          type: object
          required: [code, message, field]
          properties:
            code:
              type: string
              description: a stable word
              enum:
                - malformed_http
                - malformed_query
                - malformed_json
                - missing_parameter
                - bad_parameter
                - unauthorized
                - forbidden
                - wrong_station
                - not_found
                - unknown_profile
                - unknown_version
                - unknown_test
                - unknown_measurement
                - unknown_unit
                - unknown_job
                - method_not_allowed
                - conflict
                - profile_exists
                - no_active_version
                - idempotency_conflict
                - job_not_done
                - nothing_to_apply
                - already_applied
                - body_too_large
                - unsupported_media_type
                - invalid_trace
                - invalid_input
                - invalid_profile
                - numerical_failure
                - too_many_measurements
                - not_decisive
                - stopping
                - internal
            message: {type: string}
            field:
              type: string
              nullable: true
              description: the JSON field, query parameter, header or CSV location at fault
      example:
        error:
          code: invalid_trace
          message: 'channels.T_tb: has 1999 samples but t has 2001 (ragged channels)'
          field: channels.T_tb

    Health:
      type: object
      required: [status, schema_version, active_profiles, time]
      properties:
        status: {type: string, enum: [ok, stopping]}
        schema_version: {type: integer}
        active_profiles:
          type: array
          items:
            type: object
            properties:
              profile: {type: string}
              version: {type: integer}
        time: {type: string, format: date-time}

    RouteList:
      type: object
      required: [service, openapi, routes]
      properties:
        service: {type: string, enum: [epsqc]}
        openapi: {type: string, example: server/openapi.yaml}
        routes:
          type: array
          items:
            type: object
            required: [method, path, role, summary]
            properties:
              method: {type: string, example: POST}
              path: {type: string, example: /api/v1/measurements}
              role: {type: string, enum: [none, viewer, station, engineer, admin]}
              summary: {type: string}

    Submission:
      type: object
      description: a station's submission (shared/interface.md)
      required: [serial, station, profile, test, channels]
      properties:
        serial:
          type: string
          minLength: 1
          maxLength: 128
          example: EPS-2026-000123
          description: the unit; identifiers have no control characters
        station: {type: string, minLength: 1, maxLength: 128, example: L1-EOL-03}
        profile: {type: string, minLength: 1, maxLength: 128, example: sp-eps-paper}
        test: {type: string, minLength: 1, maxLength: 128, example: pulse}
        line:
          type: string
          maxLength: 128
          description: default the station's name up to its first '-' (L1-EOL-03 -> L1)
        measured_at:
          type: string
          format: date-time
          description: ISO-8601 with a zone (Z or +hh:mm); default the time it was received
          example: '2026-12-14T07:12:00Z'
        idempotency_key:
          type: string
          maxLength: 128
          description: unique per station; a retry with it answers the first result (200)
        channels:
          type: object
          description: |
            channel name (shared/model-spec.md §6: t, T_in, T_tb, theta_sw, ...) -> samples;
            `t` is required and strictly increasing; every channel has as many samples as `t`;
            every sample is a finite number
          required: [t]
          properties:
            t:
              type: array
              description: sample times, strictly increasing (default unit s)
              items: {type: number}
          additionalProperties:
            type: array
            items: {type: number}
          example:
            t: [0, 0.001, 0.002]
            T_in: [0, 0, 0]
            T_tb: [0, 0.0001, 0.0002]
            theta_sw: [0, 0.0003, 0.0005]
        units:
          type: object
          description: channel -> unit (s, ms; rad, deg; m, mm; N*m, Nm, N·m, N*mm; N; rad/s, deg/s); default SI
          additionalProperties: {type: string}
          example: {theta_sw: deg}

    Violation:
      type: object
      required: [kind, name, value, limit, t_from, t_to, message]
      properties:
        kind: {type: string, enum: [envelope, metric, parameter]}
        name:
          type: string
          description: channel, metric (rms.T_tb, theta_sw_final) or parameter address
          example: lugre_worm.F_C
        value: {type: number, description: 'the measured value (envelope: the largest excess)'}
        limit: {type: number, description: the limit it broke}
        t_from: {type: number, description: '[s]'}
        t_to: {type: number, description: '[s]'}
        message:
          type: string
          example: 'lugre_worm.F_C = 2.001 N (2x nominal), outside [0.6, 1.6]'

    Verdict:
      type: object
      description: the check result, as stored and as repeated for an idempotent retry
      required: [id, verdict, test, message, violations, metrics, serial, station, line, profile,
                 profile_version, measured_at, received_at, attempt, retest]
      properties:
        id: {type: integer, description: the measurement id}
        verdict:
          type: string
          enum: [pass, fail, invalid]
          description: |
            pass: within every band; fail: a band is violated (the unit is out of tolerance);
            invalid: the station did not apply the test's excitation (reason input_mismatch)
        reason: {type: string, enum: [input_mismatch], description: only for invalid}
        message: {type: string}
        test: {type: string}
        violations:
          type: array
          items: {$ref: '#/components/schemas/Violation'}
        metrics:
          type: object
          additionalProperties: true
          description: |
            every computed metric, SI: rms, max, lag (per channel), envelope (samples_outside per
            channel), theta_sw_final, T_tb_peak, T_tb_peak_time, parameters (value, nominal,
            identifiable)
        serial: {type: string}
        station: {type: string}
        line: {type: string}
        profile: {type: string}
        profile_version: {type: integer}
        measured_at: {type: string, format: date-time}
        received_at: {type: string, format: date-time}
        attempt: {type: integer, minimum: 1, description: submissions of this serial and test so far}
        retest: {type: boolean}

    MeasurementRow:
      type: object
      required: [id, serial, station, line, test, profile, profile_version, measured_at, verdict]
      properties:
        id: {type: integer}
        serial: {type: string}
        station: {type: string}
        line: {type: string}
        test: {type: string}
        profile: {type: string}
        profile_version: {type: integer}
        measured_at: {type: string, format: date-time}
        verdict: {type: string, enum: [pass, fail, invalid]}

    MeasurementDetail:
      allOf:
        - $ref: '#/components/schemas/MeasurementRow'
        - type: object
          required: [result]
          properties:
            result:
              type: object
              nullable: true
              description: the Verdict answered when it was submitted (null if none is stored)
              allOf:
                - $ref: '#/components/schemas/Verdict'
            channels:
              type: object
              description: with ?trace=1, SI
              additionalProperties:
                type: array
                items: {type: number}
            units: {type: string, enum: [SI], description: 'with ?trace=1'}

    Unit:
      type: object
      required: [serial, verdict, tests, measurements]
      properties:
        serial: {type: string}
        verdict: {type: string, enum: [pass, not_passed]}
        tests:
          type: object
          description: test -> its attempts and its last measurement
          additionalProperties:
            type: object
            properties:
              attempts: {type: integer}
              last: {$ref: '#/components/schemas/MeasurementRow'}
        measurements:
          type: array
          items: {$ref: '#/components/schemas/MeasurementRow'}

    ProfileDocument:
      type: object
      description: |
        A profile (shared/interface.md "Profile files"): name, model (parameters, effects), tests
        (excitation, sample_rate, bands) and any other keys (history, ...), which are kept.
      additionalProperties: true
      properties:
        name: {type: string}
        model: {type: object, additionalProperties: true}
        tests: {type: object, additionalProperties: true}
      example:
        name: sp-eps-paper
        model: {parameters: {J_sw: 0.03}, effects: [{type: lugre_worm, params: {}}]}
        tests: {pulse: {excitation: {type: pulse}, sample_rate: 1000}}

    ProfileSummary:
      type: object
      required: [name, created_at, latest_version, active_version]
      properties:
        name: {type: string}
        created_at: {type: string, format: date-time}
        latest_version: {type: integer}
        active_version: {type: integer, nullable: true}

    ProfileVersion:
      type: object
      required: [version, author, comment, created_at, active]
      properties:
        version: {type: integer}
        author: {type: string, description: the token name that stored it}
        comment: {type: string}
        created_at: {type: string, format: date-time}
        active: {type: boolean}

    VersionCreated:
      type: object
      required: [profile, version]
      properties:
        profile: {$ref: '#/components/schemas/ProfileSummary'}
        version: {$ref: '#/components/schemas/ProfileVersion'}

    Diff:
      type: object
      required: [profile, from, to, changes, patch]
      properties:
        profile: {type: string}
        from: {type: integer}
        to: {type: integer}
        changes:
          type: array
          description: one entry per changed leaf (a parameter, a band limit, an effect)
          items:
            type: object
            required: [path, from, to]
            properties:
              path: {type: string, example: /model/parameters/h_pg}
              from: {description: 'the old value (any JSON; null when added)'}
              to: {description: 'the new value (any JSON; null when removed)'}
        patch:
          type: array
          description: RFC 6902 JSON Patch from `from` to `to`
          items: {type: object, additionalProperties: true}

    ReevaluateRequest:
      type: object
      description: '`version` (a stored version) or `document` (a draft, not stored); filters optional'
      properties:
        version: {type: integer, minimum: 1}
        document: {$ref: '#/components/schemas/ProfileDocument'}
        from: {type: string, format: date-time}
        to: {type: string, format: date-time}
        line: {type: string}
        test: {type: string}

    ReevaluateResult:
      type: object
      required: [profile, draft, measurements, stored, with_draft, changed, violations_by_band]
      properties:
        profile: {type: string}
        draft:
          description: the version number, or the string "document"
          oneOf:
            - {type: integer}
            - {type: string, enum: [document]}
        measurements: {type: integer, description: how many were re-checked}
        stored: {$ref: '#/components/schemas/VerdictCounts'}
        with_draft: {$ref: '#/components/schemas/VerdictCounts'}
        changed:
          type: array
          items:
            type: object
            properties:
              id: {type: integer}
              serial: {type: string}
              test: {type: string}
              measured_at: {type: string, format: date-time}
              stored: {type: string, enum: [pass, fail, invalid]}
              draft: {type: string, enum: [pass, fail, invalid]}
              first_violation: {type: string}
        violations_by_band:
          type: object
          description: '"kind:name" -> how many re-checked measurements violate it with the draft'
          additionalProperties: {type: integer}

    VerdictCounts:
      type: object
      required: [pass, fail, invalid]
      properties:
        pass: {type: integer}
        fail: {type: integer}
        invalid: {type: integer}

    LabJobRequest:
      type: object
      required: [kind, profile]
      description: name the measurements by `measurement_ids` or `serials` (at most 50 measurements)
      properties:
        kind: {type: string, enum: [compare, diagnose, fit]}
        profile: {type: string}
        version: {type: integer, description: default the active version}
        measurement_ids:
          type: array
          items: {type: integer, minimum: 1}
        serials:
          type: array
          items: {type: string, minLength: 1}
        free:
          type: array
          description: fit only (required there) - parameter addresses
          items: {type: string}
          example: [lugre_worm.F_C, h_pg]
        parameters:
          type: boolean
          default: true
          description: diagnose only - also try the base parameters

    LabJob:
      type: object
      required: [id, kind, state, progress, progress_text, owner, profile, profile_version,
                 measurement_ids, created_at, applied_version]
      properties:
        id: {type: integer}
        kind: {type: string, enum: [compare, diagnose, fit]}
        state: {type: string, enum: [queued, running, done, failed, cancelled]}
        progress: {type: number, minimum: 0, maximum: 1}
        progress_text: {type: string, example: 'candidate 7 of 23 (rack_backlash), best so far: rack_backlash'}
        owner: {type: string}
        profile: {type: string}
        profile_version: {type: integer}
        measurement_ids:
          type: array
          items: {type: integer}
        created_at: {type: string, format: date-time}
        started_at: {type: string, format: date-time}
        finished_at: {type: string, format: date-time}
        free:
          type: array
          items: {type: string}
        error:
          type: object
          properties:
            code: {type: string, enum: [invalid_input, numerical_failure, internal, cancelled]}
            message: {type: string}
        applied_version: {type: integer, nullable: true}
        result:
          type: object
          additionalProperties: true
          description: |
            when done (GET /api/v1/lab/jobs/{id} only): the lab's JSON - compare (schema
            epsqc.compare/1), diagnose (verdict, noise, baseline, candidates, ...: interface.md)
            or fit; see docs/model-lab.md

    Token:
      type: object
      required: [id, name, role, created_at, station, revoked_at]
      properties:
        id: {type: integer}
        name: {type: string}
        role: {type: string, enum: [admin, engineer, station, viewer]}
        created_at: {type: string, format: date-time}
        station: {type: string, nullable: true}
        revoked_at: {type: string, format: date-time, nullable: true}
