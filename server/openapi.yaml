openapi: 3.0.3
info:
  title: epsqc HTTP API
  version: 0.1.0
  description: |
    The HTTP API of `epsqc serve`, the end-of-line quality checker for electric power steering
    units. A station POSTs each unit's measured trace and gets the verdict against the active
    profile's tolerance bands; line leads read the shift report; engineers manage profiles
    (immutable versions, by hand or by teach-in from known-good units) and run the model lab on
    stored measurements; admins manage tokens. The guide with examples is `docs/http-api.md`;
    this file is kept to the route tables in `server/api/routes_*.cpp`.

    **Authentication.** Every `/api/v1/...` route except `GET /api/v1` needs
    `Authorization: Bearer TOKEN` (tokens come from `epsqc token create` or `POST /api/v1/tokens`).
    Roles are ordered `viewer < station < engineer < admin`; a route needs the role named in its
    description *or higher* (the `x-epsqc-role` extension says the same, machine-readably).
    `GET /healthz`, `GET /metrics`, `GET /api/v1` and `/login` are public.

    **Pages.** Routes for people in a browser (`GET /reports/shift`) accept the token from the
    Bearer header or, without that header, from the `epsqc_token` cookie that `POST /login` sets
    (`cookieAuth`). A page opened without any token answers 401 with a small HTML page that
    redirects to `/login?next=PATH`. API routes never read the cookie.

    **Errors.** Every error is JSON, `{"error": {"code", "message", "field"}}`, where `code` is a
    stable word (listed per status below and in docs/http-api.md), `message` a sentence for a
    person and `field` the JSON field, query parameter, header or CSV location at fault (or
    null). Answers every route can give: `400 malformed_query` (a bad percent escape in the query
    string), `400 malformed_http` (not HTTP/1.1), `413 body_too_large` (the body exceeds
    `body_limit`, 32 MiB by default: a `Content-Length` over it is refused as soon as the header
    is read, field `Content-Length`, before the body is sent if the client asked
    `Expect: 100-continue`; a chunked body when it passes the limit, field `body`; the
    connection is closed), `500 internal` (a bug or the database failing; the daemon logs the
    cause). A path no route knows answers `404 not_found`; a known path with another method
    answers `405 method_not_allowed` with an `Allow` header.

    **JSON bodies.** A field of the wrong JSON type is `422 invalid_input`, never a 500: routes
    name the field they check (`field`), and any other mistyped field is answered the same with
    `field` null and nlohmann's message ("type must be string, but is number"). A submission
    names its fields itself (`422 invalid_trace`). A version number in a body (`activate`,
    `reevaluate`, `teach-in`, lab jobs) must be an integer from 1 to 1000000, else
    `422 invalid_input` (field `version`).
servers:
  - url: http://127.0.0.1:8080
    description: the default `epsqc serve --listen`
tags:
  - name: operations
    description: health, metrics, the route list, browser log-in
  - name: measurements
    description: station submissions, stored measurements and units
  - name: profiles
    description: benchmark profiles and their immutable versions, re-evaluation, teach-in
  - name: reports
    description: the shift report (JSON and the printable page) and its exports (CSV, Q-DAS DFQ)
  - name: spc
    description: statistical process control of the stored metrics (docs/spc.md)
  - name: lab
    description: the model lab (compare, diagnose, fit) and re-evaluations as background jobs
  - name: tokens
    description: API tokens (admin)
  - name: console
    description: the plant console in a browser (its page, files and session)

security:
  - bearerAuth: []

paths:
  /healthz:
    get:
      tags: [operations]
      operationId: health
      summary: Readiness
      description: |
        Public. 200 once the database answers a query on a pooled connection (`status` is
        `stopping` during a graceful stop). When the database does not answer, 503 with
        `{"status": "unavailable", "error": "..."}`, so a load balancer or a watchdog sees it.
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
        '503':
          description: the database does not answer
          content:
            application/json:
              schema: {$ref: '#/components/schemas/HealthUnavailable'}

  /metrics:
    get:
      tags: [operations]
      operationId: metrics
      summary: Prometheus metrics
      description: |
        Public. Prometheus text exposition format 0.0.4: `epsqc_http_requests_total{route,status}`,
        `epsqc_http_request_duration_seconds{route}` (histogram), `epsqc_verdicts_total{verdict}`,
        `epsqc_db_duration_seconds{operation}` (histogram: `authenticate`,
        `record_measurement`, `search_units`), `epsqc_benchmark_prepare_seconds` (histogram: simulating a
        submission's benchmark on a cache miss; the daemon caches the prepared benchmark per
        profile version x test x sample grid), `epsqc_benchmark_cache_hits_total` (submissions
        whose benchmark was cached), `epsqc_lab_jobs_total{state}`. Requests answered before
        they reach the API (413, malformed HTTP) are not counted.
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
        Public. An HTML form where a person pastes a token; it posts to `POST /login`. Every
        route accepts the token from the `epsqc_token` cookie this sets (the console's pages
        and its API calls); a change made with the cookie needs the session's `X-CSRF-Token`
        header (`GET /api/v1/session`) and this daemon's Origin (docs/console.md).
      security: []
      x-epsqc-role: none
      parameters:
        - name: next
          in: query
          description: the local path to go to after logging in (default `/`, the console);
            used only if, decoded, it starts with one `/` and has no `//`, no backslash, no
            control character and at most 512 bytes; anything else is replaced by the default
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
            Logged in: `Set-Cookie: epsqc_token=TOKEN; Path=/; Max-Age=43200; HttpOnly;
            SameSite=Strict` (Max-Age from `session_hours`; `; Secure` added when the daemon
            serves TLS) and a redirect to `next` (a local path; default `/`, the console).
          headers:
            Location: {schema: {type: string}}
            Set-Cookie: {schema: {type: string}}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401':
          description: '`unauthorized` (field `token`): the token is unknown or revoked'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '403':
          description: '`cross_origin` (field `Origin`): posted from another site''s page'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '413': {$ref: '#/components/responses/PayloadTooLarge'}

  /logout:
    get:
      tags: [operations]
      operationId: logoutLink
      summary: Log out (expires the epsqc_token cookie)
      security: []
      x-epsqc-role: none
      responses:
        '303':
          description: '`Set-Cookie: epsqc_token=; Path=/; Max-Age=0; ...` and a redirect to `/login`'
          headers:
            Location: {schema: {type: string}}
            Set-Cookie: {schema: {type: string}}
        '403':
          description: '`cross_origin`: from another site''s page'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
    post:
      tags: [operations]
      operationId: logout
      summary: Log out (expires the epsqc_token cookie)
      security: []
      x-epsqc-role: none
      responses:
        '303':
          description: '`Set-Cookie: epsqc_token=; Path=/; Max-Age=0; ...` and a redirect to `/login`'
          headers:
            Location: {schema: {type: string}}
            Set-Cookie: {schema: {type: string}}
        '403':
          description: '`cross_origin`: from another site''s page'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}

  /:
    get:
      tags: [console]
      operationId: console
      summary: The plant console (one page; its script reads /api/v1 with the session cookie)
      description: |
        Role **viewer** or higher, from the `epsqc_token` cookie of `POST /login` (or a Bearer
        header). Without a token: 401 with an HTML redirect to `/login?next=/`. The page holds
        no data; `Content-Security-Policy` allows only this daemon's own script, style and API.
        docs/console.md describes the pages.
      x-epsqc-role: viewer
      responses:
        '200':
          description: the console's page
          content:
            text/html:
              schema: {type: string}
        '401':
          description: 'no token: an HTML page redirecting to `/login?next=/`'
          content:
            text/html:
              schema: {type: string}

  /console/{file}:
    get:
      tags: [console]
      operationId: consoleFile
      summary: The console's script, style and chart library (embedded in the binary)
      description: |
        Public: `app.js`, `app.css`, `uplot.js`, `uplot.css`. `Cache-Control: no-cache` (a
        browser revalidates, so an upgrade never leaves an old script against a new API).
      security: []
      x-epsqc-role: none
      parameters:
        - name: file
          in: path
          required: true
          schema: {type: string, example: app.js}
      responses:
        '200':
          description: the file
          content:
            text/javascript:
              schema: {type: string}
            text/css:
              schema: {type: string}
        '404':
          description: '`not_found` (field `file`): no such console file'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}

  /favicon.ico:
    get:
      tags: [console]
      operationId: favicon
      summary: No icon (204), so a browser's request for one is not a 404
      security: []
      x-epsqc-role: none
      responses:
        '204':
          description: no content

  /api/v1/session:
    get:
      tags: [console]
      operationId: session
      summary: Who is logged in, the role, and the session's CSRF token
      description: |
        Role **viewer** or higher. `csrf_token` is set when the token came from the
        `epsqc_token` cookie: the console sends it as `X-CSRF-Token` with every change (POST,
        DELETE), which is refused without it (`403 csrf_token`) or from another site's Origin
        (`403 cross_origin`). Null for a Bearer client, which needs none.
      x-epsqc-role: viewer
      responses:
        '200':
          description: the session
          content:
            application/json:
              schema:
                type: object
                required: [name, role, station, csrf_token, session_max_age_seconds]
                properties:
                  name: {type: string, description: the token's name}
                  role: {type: string, enum: [viewer, station, engineer, admin]}
                  station: {type: string, nullable: true}
                  csrf_token: {type: string, nullable: true, description: 64 hex digits}
                  session_max_age_seconds: {type: integer}
        '401': {$ref: '#/components/responses/Unauthorized'}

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
        submission answers `200` with the *first* answer and stores nothing. The repeat is
        compared with the stored measurement on serial, profile, test and trace (channels and
        samples, in SI); any difference is `409 idempotency_conflict`.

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
            `json_limit`: nested deeper than 8 levels, more values or a longer string than a
            submission may have (`field` is where: `units`, `channels.t`, `serial`).
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403':
          description: |
            `forbidden`: the role is below station; `wrong_station` (field `station`): the token
            is bound to another station; `unbound_station_token`: a station token without a
            station (made by an older epsqc).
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
            `idempotency_conflict` (field `idempotency_key`): the station used the key for a
            measurement with another serial, profile, test or trace.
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
            `grid_mismatch` (field `t`): not sampled on the test's grid (count, mean rate within
            2 %, span); `measured_at_out_of_window` (field `measured_at`): more than
            `measured_at_past_hours` before or `measured_at_future_seconds` after its receipt.
            A station that did not apply the test's excitation is not an error: it is the verdict
            `invalid` (201).
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}
        '503':
          description: |
            `busy` (too many heavy requests or connections), `storage_unavailable` (disk full,
            read-only, locked past the busy timeout: nothing stored) or `deadline_exceeded`;
            `Retry-After` says when to send the same request (with its idempotency_key) again.
    get:
      tags: [measurements]
      operationId: listMeasurements
      summary: List measurements
      description: |
        Role: **viewer** or higher. Filters combine with AND. Ordered by `measured_at`, then id,
        **newest first** by default (`order=asc`: oldest first); `limit` (default 1000, at most
        100000, larger values are clamped) keeps the first rows of that order, so by default the
        latest.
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
        - name: order
          in: query
          description: '`asc` for oldest first; anything else (or none) is newest first'
          schema: {type: string, enum: [asc, desc], default: desc}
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

  /api/v1/units:
    get:
      tags: [measurements]
      operationId: searchUnits
      summary: Search units (one page, newest first)
      description: |
        Role **viewer** or higher. The console's units page: the measurements matching every
        given filter (AND), **newest first** by `measured_at`, then id, one page of `limit`
        rows. `next_cursor` continues from the page's last row (keyset paging: rows stored
        meanwhile never shift a page, no row repeats or is skipped); it is null on the last
        page. A cursor is valid only with the same filters (not necessarily the same `limit`);
        a garbled, cut or edited cursor, or one from another search, is 400. An empty
        parameter counts as not given; an unknown parameter is 400 (a misspelt filter would
        otherwise widen the search). Identifiers (serial_prefix, line, station, test, profile)
        are at most 128 bytes without control characters, as a submission's are. See
        docs/http-api.md ("The units search") for which filter leads and the speed figures.
      x-epsqc-role: viewer
      parameters:
        - name: serial_prefix
          in: query
          description: |
            serials beginning with these characters, exactly (case-sensitive; `%`, `_`, `*`
            are plain characters)
          schema: {type: string, maxLength: 128, example: EPS-2026-0047}
        - {name: line, in: query, schema: {type: string, maxLength: 128, example: L1}}
        - {name: station, in: query, schema: {type: string, maxLength: 128, example: L1-EOL-03}}
        - {name: test, in: query, schema: {type: string, maxLength: 128, example: pulse}}
        - name: verdict
          in: query
          description: the result's verdict
          schema: {type: string, enum: [pass, fail, invalid]}
        - name: unit_verdict
          in: query
          description: |
            the unit's verdict over its test plan as it stands now (core/eol/unit_verdict.hpp,
            docs/shift-reports.md): every result of the units with that verdict
          schema: {type: string, enum: [pass, fail, invalid, incomplete]}
        - name: from
          in: query
          description: measured at or after (ISO-8601 with a zone)
          schema: {type: string, format: date-time, example: '2026-12-14T06:00:00Z'}
        - name: to
          in: query
          description: measured before (ISO-8601 with a zone); after `from`
          schema: {type: string, format: date-time, example: '2026-12-14T14:00:00Z'}
        - name: profile
          in: query
          description: measured against any version of this profile
          schema: {type: string, maxLength: 128, example: sp-eps-paper}
        - name: profile_version
          in: query
          description: only that version of `profile` (needs `profile`)
          schema: {type: integer, minimum: 1, maximum: 1000000}
        - name: limit
          in: query
          description: rows per page
          schema: {type: integer, minimum: 1, maximum: 500, default: 50}
        - name: cursor
          in: query
          description: the previous page's `next_cursor` (opaque, 32 characters)
          schema: {type: string}
      responses:
        '200':
          description: one page
          content:
            application/json:
              schema:
                type: object
                required: [units, next_cursor, limit]
                properties:
                  units:
                    type: array
                    items: {$ref: '#/components/schemas/UnitSearchRow'}
                  next_cursor:
                    type: string
                    nullable: true
                    description: the next page's `cursor`; null on the last page
                  limit: {type: integer}
        '400':
          description: |
            `bad_parameter`, its field named: `verdict` (not pass, fail or invalid), `from` or
            `to` (not ISO-8601 with a zone; `to` not after `from`), `limit` (not an integer in
            1..500), `profile_version` (not an integer in 1..1000000, or without `profile`),
            `cursor` (garbled, edited, or from a search with other filters), an identifier
            over 128 bytes or with a control character, an unknown parameter (the field is its
            name); `malformed_query`
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/measurements/{id}/envelope:
    get:
      tags: [measurements]
      operationId: getMeasurementEnvelope
      summary: A measurement against its benchmark and tolerance envelope, sample by sample
      description: |
        Role **viewer** or higher. What the stored verdict judged, for the console's unit
        page: the measured trace (SI) of every compared channel against the benchmark response
        of the profile version it was checked against (prepared on the measurement's own grid:
        usually still cached from the submission, else simulated, within the request
        deadline), the envelope bench ∓ (abs + rel·|bench|) with each sample's window, the
        residual measured − bench, and the indices of the samples outside. They are computed by
        the check's own code (`BuildEnvelopeView`, core/eol/check.hpp), so `samples_outside` of
        a banded channel equals the stored `metrics.envelope.CH.samples_outside`; `consistent`
        says whether it does. No lag is compensated (sample k against the benchmark's sample
        k, as the verdict compares). An `invalid` unit (T_in not the excitation) is shown too:
        `judged` is false and `input_mismatch` says why the check judged no envelope.
        Size: the trace is bounded by its test's grid (checked at submission); an answer of
        more than 1 500 000 numbers (t plus six per sample and channel) is refused with
        `envelope_too_large`: select channels with `channels=`. The paper's 10 s chirp with its
        two channels is 130 000 numbers (~2.5 MB).
      x-epsqc-role: viewer
      parameters:
        - $ref: '#/components/parameters/IdPath'
        - name: channels
          in: query
          description: |
            comma-separated compared channels to include, in the trace's column order
            (default: all: those of the trace the model produces, without t and T_in)
          schema: {type: string, example: 'T_tb,theta_sw'}
      responses:
        '200':
          description: the envelope view
          content:
            application/json:
              schema: {$ref: '#/components/schemas/EnvelopeView'}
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
        '409':
          description: |
            `no_result` (field `id`): no result is stored for the measurement;
            `envelope_unavailable` (field `id`): its profile version is gone, or the stored
            trace or version cannot be checked by this epsqc (the message says why)
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '422':
          description: |
            `unknown_channel` (field `channels`): not a compared channel of the measurement;
            `envelope_too_large` (field `channels`): more than 1 500 000 numbers;
            `numerical_failure`: the benchmark simulation diverged
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}
        '503':
          description: '`busy` or `deadline_exceeded` (preparing the benchmark); `Retry-After`'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}

  /api/v1/units/{serial}:
    get:
      tags: [measurements]
      operationId: getUnit
      summary: Every result of one unit, retests counted
      description: |
        Role **viewer** or higher. `verdict` is the **unit verdict** over the test plan of the
        version its most recently stored result was checked against (docs/shift-reports.md,
        one definition for every report): `pass` when the last result of every required test
        passed, `fail` when one failed, `invalid` when none failed and one is invalid,
        `incomplete` when a required test has no result yet. `unit` says how it came about;
        `probable_causes` are the unit's, from one screening over the last trace of each
        required test, searched when the last of them came in and the unit failed (empty
        otherwise; each result keeps its own). At most the 10000 oldest measurements are read.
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
                version: {$ref: '#/components/schemas/VersionNumber'}
                reason:
                  type: string
                  maxLength: 1000
                  description: why it is activated, kept in the audit row's details (the
                    console asks for it); one line, no control characters (else 422
                    `invalid_input`, field `reason`)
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
          description: |
            `invalid_input` (field `version`): the body is not an object, or `version` is not an
            integer from 1 to 1000000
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
        At most 5000 measurements. It runs as a background job in the lab's queue (kind
        `reevaluate`): the answer is 202 with the job; follow its `Location`
        (`GET /api/v1/lab/jobs/{id}`, progress "re-evaluated 120 of 412 measurements") for the
        result (ReevaluateResult), cancel it with `DELETE`. A full queue is 429 `queue_full`.
      x-epsqc-role: engineer
      parameters:
        - $ref: '#/components/parameters/ProfileName'
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/ReevaluateRequest'}
      responses:
        '202':
          description: queued; the job's `result`, once done, is a ReevaluateResult
          headers:
            Location:
              schema: {type: string, example: /api/v1/lab/jobs/7}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/LabJob'}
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
            `version` is not an integer from 1 to 1000000 (field `version`), `from`/`to` is not
            an ISO-8601 time with a zone, or `line`/`test` is not a string (field naming the
            filter); `invalid_profile` or `invalid_input`: the draft document does not validate;
            `too_many_measurements` (field `from`): more than 5000 match; `deadline` outside
            (0, 600] (field `deadline`).
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '429':
          description: '`queue_full`, with Retry-After'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/profiles/{name}/teach-in:
    post:
      tags: [profiles]
      operationId: teachIn
      summary: Derive a test's bands from known-good units (a new version)
      description: |
        Role **engineer** or higher. Teaches the bands of one test from stored known-good
        measurements of this profile and test (`epsqc teach-in`; method in docs/check.md
        "Teach-in": mean + k sigma per band item, never narrower than a minimum width) and
        stores the result as a new version: the base version (default the active one) with that
        test's `bands` replaced, the model, the other tests and keys such as `history` kept. Not
        active unless `"activate": true`; audited as any new version. Runs inside the request
        (one parameter fit per unit).
      x-epsqc-role: engineer
      parameters:
        - $ref: '#/components/parameters/ProfileName'
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/TeachInRequest'}
      responses:
        '201':
          description: the new version
          headers:
            Location:
              description: /api/v1/profiles/{name}/versions/{version}
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/TeachInCreated'}
        '400': {$ref: '#/components/responses/MalformedJson'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404':
          description: |
            `unknown_profile` (field `name`); `unknown_version` (field `version`);
            `unknown_test` (field `test`): the base version has no such test
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '409':
          description: '`no_active_version` (field `version`): no `version` given and none is active'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '413': {$ref: '#/components/responses/PayloadTooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '422':
          description: |
            `invalid_input`: the body is not an object; `test` missing or not a string;
            neither `measurement_ids` nor `serials`, or not an array of integers / strings;
            more than 1000 units; `k` or `window` not a number > 0; `version` not an integer
            from 1 to 1000000; `activate` not a boolean (field null); `comment` not a string,
            longer than 1000 bytes or with a control character but a tab (field `comment`).
            Also what the teach-in refuses, naming the unit where one is at fault: fewer than 5
            units, units on different sample grids or with different channels, a unit whose
            T_in does not follow the excitation, a parameter the fit cannot identify on a unit.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/reports/shift:
    get:
      tags: [reports]
      operationId: shiftReport
      summary: The shift report (JSON)
      description: |
        Role **viewer** or higher. What a line lead reads at shift handover: units tested,
        passed, failed, invalid, first-pass and final yield, retests, the units that did not
        pass and why, per hour, line, station and test (definitions and every key:
        docs/shift-reports.md). The shifts and the plant's time zone are the config keys
        `shifts` and `time_zone` (default A 06:00-14:00, B 14:00-22:00, C 22:00-06:00, UTC).
        Without `date` and `shift`: the shift running now.
      x-epsqc-role: viewer
      parameters:
        - $ref: '#/components/parameters/ShiftDate'
        - $ref: '#/components/parameters/ShiftName'
        - $ref: '#/components/parameters/ShiftLine'
      responses:
        '200':
          description: the report
          content:
            application/json:
              schema: {$ref: '#/components/schemas/ShiftReport'}
        '400': {$ref: '#/components/responses/ShiftBadQuery'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '500': {$ref: '#/components/responses/Internal'}

  /reports/shift:
    get:
      tags: [reports]
      operationId: shiftReportPage
      summary: The shift report as a printable page
      description: |
        Role **viewer** or higher; a *page*: the token comes from the Bearer header or the
        `epsqc_token` cookie set by `POST /login`. The same report as `GET
        /api/v1/reports/shift` (same query), rendered from its JSON as one self-contained HTML
        page (charts inlined, opens offline, prints on white paper). Errors are JSON, as on the
        API route.
      x-epsqc-role: viewer
      security:
        - bearerAuth: []
        - cookieAuth: []
      parameters:
        - $ref: '#/components/parameters/ShiftDate'
        - $ref: '#/components/parameters/ShiftName'
        - $ref: '#/components/parameters/ShiftLine'
      responses:
        '200':
          description: the page
          content:
            text/html:
              schema: {type: string}
        '400': {$ref: '#/components/responses/ShiftBadQuery'}
        '401':
          description: |
            Without any token: an HTML page that redirects to `/login?next=/reports/shift`
            (with `WWW-Authenticate: Bearer realm="epsqc"`). With an unknown or revoked token:
            the JSON `unauthorized`.
          headers:
            WWW-Authenticate: {schema: {type: string}}
          content:
            text/html:
              schema: {type: string}
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/spc:
    get:
      tags: [spc]
      operationId: spcChart
      summary: I-MR control chart, run rules and capability of one metric of one station
      description: |
        Role **viewer** or higher. The values of one metric (`rms.T_tb`, `theta_sw_final`,
        `parameters.lugre_worm.F_C`, ...) of the pass/fail results of one station and test in a
        period, oldest first, as an individuals/moving-range chart (CL = mean, sigma_hat =
        MRbar/1.128, limits CL +- 3 sigma_hat, MR chart UCL = 3.267 MRbar), with the points that
        break Nelson's rules N1-N8 (or the Western Electric rules WE1-WE4), and Cp, Cpk, Pp,
        Ppk against the band's limits of the profile version of the newest point (rms and max
        are one-sided: USL only). Invalid results and not-identifiable parameter estimates are
        skipped and counted. A number that cannot be computed is null with a reason, never inf
        or NaN. One chart is one test: without `test`, the first test of the test plan of the
        profile version of the station's newest result in the period (the first of the plan
        whose results carry the metric), and the answer says so (`test_default`,
        `test_default_reason`, `test_plan`). Formulas, rules, limits and every key: docs/spc.md.
      x-epsqc-role: viewer
      parameters:
        - {name: station, in: query, required: true, schema: {type: string, maxLength: 128}}
        - name: metric
          in: query
          required: true
          description: |
            `rms.CHANNEL`, `max.CHANNEL`, `lag.CHANNEL`, `theta_sw_final`, `T_tb_peak`,
            `T_tb_peak_time` or `parameters.ADDRESS` (GET /api/v1/spc/metrics lists them)
          schema: {type: string, maxLength: 128, pattern: '^[A-Za-z0-9_.]+$', example: rms.T_tb}
        - name: test
          in: query
          description: |
            the profile test (GET /api/v1/spc/metrics lists a station's tests). Default: the
            first test of the test plan of the profile version of the station's newest result
            in the period that carries the metric (`test_default` is then true)
          schema: {type: string, maxLength: 128, example: pulse}
        - {name: line, in: query, description: only this line's results, schema: {type: string}}
        - $ref: '#/components/parameters/SpcFrom'
        - $ref: '#/components/parameters/SpcTo'
        - name: limit
          in: query
          description: the newest N values of the period (`truncated` says if there were more)
          schema: {type: integer, minimum: 1, maximum: 5000, default: 1000}
        - name: rules
          in: query
          schema: {type: string, enum: [nelson, western_electric], default: nelson}
        - name: baseline
          in: query
          description: |
            the chart's centre and sigma from the first k points only, every point judged
            against them (capability still uses all points); at most the number of points
          schema: {type: integer, minimum: 2, maximum: 5000}
      responses:
        '200':
          description: the chart (`n` 0 and a `reason` if the period has no value of the metric)
          content:
            application/json:
              schema: {$ref: '#/components/schemas/SpcChart'}
        '400':
          description: |
            `missing_parameter` (field `station` or `metric`); `bad_parameter` (field `metric`:
            not a metric name; `from`/`to`: not an ISO-8601 time with a zone; `limit`,
            `baseline`, `rules`, `station`, `test`, `line`: out of range, unknown, too long);
            `malformed_query`
  /api/v1/reports/shift.csv:
    get:
      tags: [reports]
      operationId: shiftResultsCsv
      summary: A shift's results as CSV
      description: |
        Role **viewer** or higher. One record per result (every attempt) of the units measured
        in the shift window, in measurement order: measurement id, serial, station, line, test,
        profile, profile version, `measured_at` (UTC), attempt, verdict, the characteristic
        values (SI, the unit in the column name: `rms_T_tb_Nm`, `lag_T_tb_s`,
        `theta_sw_final_rad`, `param_lugre_worm_F_C_N`, ...; empty where a result has none),
        the number of violations, the violated bands, the top probable cause and the station's
        message. RFC 4180 (CRLF, quotes doubled), UTF-8 without BOM; a text cell starting with
        `=`, `+`, `-`, `@`, tab, CR or LF gets a leading apostrophe (formula injection), numbers
        never. At most 50000 results (`too_many_results` beyond, counted before anything is
        read). Columns, units and the guard: docs/exports.md.
      x-epsqc-role: viewer
      parameters:
        - $ref: '#/components/parameters/ShiftDate'
        - $ref: '#/components/parameters/ShiftName'
        - $ref: '#/components/parameters/ShiftLine'
      responses:
        '200':
          description: the CSV file
          headers:
            Content-Disposition:
              description: '`attachment; filename="epsqc-shift-DATE-SHIFT[-LINE].csv"`'
              schema: {type: string}
          content:
            text/csv:
              schema: {type: string}
        '400': {$ref: '#/components/responses/ShiftBadQuery'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '422':
          description: '`too_many_results` (field `line` when no line was given): more than 50000 results'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/reports/shift.dfq:
    get:
      tags: [reports]
      operationId: shiftResultsDfq
      summary: A shift's characteristic values as a Q-DAS AQDEF file (DFQ)
      description: |
        Role **viewer** or higher. The shift's **units**, the format plant CAQ systems import:
        one part block per profile version the units were judged under (each from its own
        `K0100`: `K1001` profile, `K1002` version and test plan, `K1900`), its characteristics
        every metric and identified parameter of every test of the plan (`K2001`
        `pulse.rms_T_tb`, `K2002`, `K2022` decimal places, `K2101` nominal, `K2110`/`K2111`
        the version's limits, `K2142` unit), then one value line per unit with each test's
        last result before the shift's end (missing or invalid: empty, attribute 255), and
        `K0009` (unit verdict, station, line) and `K0014` (serial). `profile` and `version`
        keep only their blocks. With `test`: the one-test file of one profile version, one
        value line per passed or failed result (`422 ambiguous_part` when the test ran under
        several versions). ASCII, CRLF; text from stations has control characters, 0x0F, 0x14
        and non-ASCII replaced by `?`. `K0004` is the plant's wall clock (`time_zone`). Every
        field: docs/exports.md.
      x-epsqc-role: viewer
      parameters:
        - $ref: '#/components/parameters/ShiftDate'
        - $ref: '#/components/parameters/ShiftName'
        - $ref: '#/components/parameters/ShiftLine'
        - name: profile
          in: query
          description: only this profile's results
          schema: {type: string, example: sp-eps-paper}
        - name: test
          in: query
          description: only this test's results
          schema: {type: string, example: pulse}
        - name: version
          in: query
          description: only the results checked against this version of the profile
          schema: {type: integer, minimum: 1, maximum: 1000000}
      responses:
        '200':
          description: the DFQ file
          headers:
            Content-Disposition:
              description: |
                `attachment; filename="epsqc-shift-DATE-SHIFT[-LINE]-PROFILE-vN-TEST.dfq"`
              schema: {type: string}
          content:
            text/plain:
              schema: {type: string}
        '400':
          description: |
            as the shift report (`bad_parameter` field `date` or `shift`, `missing_parameter`),
            and `bad_parameter` (field `version`): not an integer 1..1000000
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '422':
          description: |
            `invalid_period` (field `from` or `to`): from not before to, or more than 92 days;
            `unknown_station` (field `station`): no measurement of it is stored;
            `unknown_metric` (field `metric`): the station's results of the period do not carry
            it (the message lists those they do); `invalid_baseline` (field `baseline`): more
            than the points of the chart
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/spc/metrics:
    get:
      tags: [spc]
      operationId: spcMetrics
      summary: The stations, tests and metrics of a period (for the SPC pickers)
      description: |
        Role **viewer** or higher. Per station and test: the pass/fail and invalid results of
        the period, the profile versions and the metric names their results carry (those of
        the most recently stored pass/fail result of each version); per station the test plan
        of the profile version of its newest result and the test a chart takes by default (the
        plan's first test with metrics). At most 2000 station x test x version groups
        (`truncated`).
      x-epsqc-role: viewer
      parameters:
        - $ref: '#/components/parameters/SpcFrom'
        - $ref: '#/components/parameters/SpcTo'
        - {name: station, in: query, description: only this station, schema: {type: string}}
        - {name: line, in: query, description: only this line, schema: {type: string}}
      responses:
        '200':
          description: the stations
          content:
            application/json:
              schema: {$ref: '#/components/schemas/SpcMetrics'}
        '400':
          description: '`bad_parameter` (field `from` or `to`, `station`, `line`); `malformed_query`'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '422':
          description: '`invalid_period` (field `from` or `to`): from not before to, or more than 92 days'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '404':
          description: |
            `no_results` (field `test`, `version` or `profile`, the most specific given):
            no passed or failed result of that part in the shift
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '422':
          description: |
            `ambiguous_part` (field: the parameter to add): results of several profile versions
            or tests; the error also has `choices`, `[{"profile", "version", "test",
            "results"}]`. `too_many_results` as for the CSV
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: '#/components/schemas/Error'}
                example:
                  error:
                    code: ambiguous_part
                    message: 'shift A of 2026-12-14 has results of 2 profile versions and tests, and a DFQ holds one: give test (and profile, test, version as needed): profile=sp-eps-paper version=1 test=chirp (1 results); profile=sp-eps-paper version=1 test=pulse (5 results)'
                    field: test
                    choices:
                      - {profile: sp-eps-paper, version: 1, test: chirp, results: 1}
                      - {profile: sp-eps-paper, version: 1, test: pulse, results: 5}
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
        running one finishes). At most 200 jobs are kept: submitting beyond that forgets the
        oldest finished ones (done, failed, cancelled) first; queued and running jobs are kept.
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
            `invalid_input`: `kind`, `profile`, `version` (an integer from 1 to 1000000),
            `measurement_ids`, `serials`, `free` or `parameters` is missing or malformed; more
            than 50 measurements; a free parameter the model does not have; a stored trace the
            version cannot check.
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

    delete:
      tags: [lab]
      operationId: cancelLabJob
      summary: Cancel a queued or running job
      description: |
        Role **engineer** or higher. A queued job is cancelled and never runs (200). A running
        job is told to stop (202, still `running`, with `cancel_requested_by`): its
        simulations stop within 64 integrator steps and it ends `cancelled`, its result
        thrown away.
      x-epsqc-role: engineer
      parameters:
        - $ref: '#/components/parameters/IdPath'
      responses:
        '200':
          description: the job was queued; now `state` `cancelled`
          content:
            application/json:
              schema: {$ref: '#/components/schemas/LabJob'}
        '202':
          description: the job was running; it is told to stop (`cancel_requested_by`)
          content:
            application/json:
              schema: {$ref: '#/components/schemas/LabJob'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/UnknownJob'}
        '409':
          description: '`job_finished`: it has ended already'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}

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
            an object; `invalid_input` (field null): `candidate` not an integer, `activate` or
            `force` not a boolean; `not_decisive` (field `candidate`): pass `"force": true` to
            apply it anyway
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}

  /api/v1/lab/jobs/{id}/overlay:
    get:
      tags: [lab]
      operationId: getLabJobOverlay
      summary: A done job's runs as time series - measured, the model before and after
      description: |
        Role **engineer** or higher. For a done compare, diagnose or fit job: per run the
        measured channels the lab compares and the model simulated on the run exactly as the
        lab does for its residuals (lab integrator and tolerance, the test's T_in drive at the
        run's sample times, sensor effects applied) - `before` the job's profile version's
        model, `after` the changed model: for a diagnose job candidate `candidate` (the fitted
        model apply would store), for a fit job the fitted model, for a compare job none
        (null). RMS of measured minus model over all samples, per channel. At most 8 runs (the
        first 8, or the one `measurement` names; the others in `left_out`); a run longer than
        4000 samples is thinned to 4000 evenly spread samples (`decimation` `uniform`: indices
        round(j (samples - 1) / 3999), first and last kept, no averaging; the RMS values stay
        those of all samples). Runs on the worker pool within the request deadline. The last
        4 overlays answered are kept in memory.
      x-epsqc-role: engineer
      parameters:
        - $ref: '#/components/parameters/IdPath'
        - name: candidate
          in: query
          required: false
          description: |
            diagnose only: index into the result's `candidates` (default 0, the best; a
            diagnosis without candidates overlays `before` only)
          schema: {type: integer, minimum: 0, maximum: 999999}
        - name: measurement
          in: query
          required: false
          description: one of the job's measurement_ids, to overlay that run only
          schema: {type: integer, minimum: 1}
      responses:
        '200':
          description: the overlay
          content:
            application/json:
              schema: {$ref: '#/components/schemas/LabOverlay'}
        '400':
          description: '`bad_parameter` (field `id`, `candidate` or `measurement`); `malformed_query`'
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/UnknownJob'}
        '409':
          description: |
            `job_not_done` (queued, running, failed or cancelled); `nothing_to_overlay` (a
            reevaluate job)
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '422':
          description: |
            `invalid_input` (field `candidate`): no such candidate, or a candidate asked of a
            fit or compare job; `invalid_input` (field `measurement`): not one of the job's
            runs; `numerical_failure`: the profile's model diverges on a run
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '500': {$ref: '#/components/responses/Internal'}
        '503':
          description: |
            `deadline_exceeded` (the simulations took longer than the request deadline,
            `--request-deadline`) or `busy` (too many heavy requests); `Retry-After`
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}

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
                name:
                  type: string
                  minLength: 1
                  maxLength: 128
                  description: unique among live tokens; no control character
                role: {type: string, enum: [admin, engineer, station, viewer]}
                station:
                  type: string
                  nullable: true
                  maxLength: 128
                  description: only for a station token; binds it to one station; no control
                    character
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
        Set by `POST /login` (`HttpOnly; SameSite=Strict`, and `Secure` over TLS); accepted
        instead of the Bearer header on page routes only (`GET /reports/shift`). A page route
        without a token answers 401 with an HTML page that redirects to /login.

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
      description: stored with the version (shown in its listing); one line (a tab is
        allowed), else 422 `invalid_input` naming `comment`
      schema: {type: string, maxLength: 1000}
    Download:
      name: download
      in: query
      description: anything but `0` or `false` adds Content-Disposition (a file to save)
      schema: {type: string, example: '1'}
    ShiftDate:
      name: date
      in: query
      description: |
        the plant-local date the shift starts on (a night shift belongs to the date it starts
        on); with `shift`, or neither (the shift running now)
      schema: {type: string, format: date, example: '2026-12-14'}
    ShiftName:
      name: shift
      in: query
      description: a shift name of the calendar (exact match); with `date`, or neither
      schema: {type: string, example: A}
    ShiftLine:
      name: line
      in: query
      description: only this line's results (default, or empty, all lines)
      schema: {type: string, example: L1}

    SpcFrom:
      name: from
      in: query
      description: |
        start of the period (measured_at >= from), ISO-8601 with a zone; default `to` - 7 days;
        before `to`, at most 92 days before it
      schema: {type: string, format: date-time, example: '2026-12-01T00:00:00Z'}
    SpcTo:
      name: to
      in: query
      description: end of the period (measured_at < to), ISO-8601 with a zone; default now
      schema: {type: string, format: date-time, example: '2026-12-15T00:00:00Z'}

  responses:
    BadRequest:
      description: '`malformed_query`: a malformed percent escape in the query string;
        `bad_parameter`: a query parameter holding a NUL byte (%00), field its name'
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
        `body_too_large`: larger than `body_limit` (32 MiB by default); the connection is closed
        after the answer. A `Content-Length` over the limit is refused as soon as the header is
        read (field `Content-Length`; before the body is sent if the client asked
        `Expect: 100-continue`); a chunked body when it passes the limit (field `body`).
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    ShiftBadQuery:
      description: |
        `bad_parameter` (field `date`): not a real date `YYYY-MM-DD`; `bad_parameter` (field
        `shift`): the calendar has no such shift (the message lists its shifts);
        `missing_parameter` (field `date` or `shift`): only one of the two given, or neither
        while no shift is running now (a gap in the calendar); `malformed_query`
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
                - unknown_station
                - unknown_metric
                - invalid_period
                - invalid_baseline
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
                - too_many_results
                - ambiguous_part
                - no_results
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

    VersionNumber:
      type: integer
      minimum: 1
      maximum: 1000000
      description: |
        a profile version number; in a body anything else (a string, a fraction, 0, null) is
        `422 invalid_input` (field `version`)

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

    HealthUnavailable:
      type: object
      required: [status, error]
      properties:
        status: {type: string, enum: [unavailable]}
        error: {type: string, description: why the database did not answer}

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
            channel name (docs/model.md §6: t, T_in, T_tb, theta_sw, ...) -> samples;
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

    ProbableCause:
      type: object
      required: [kind, params, units, explained, residual_ratio, description]
      properties:
        kind: {type: string, enum: [effect, parameter]}
        effect: {type: string, description: 'kind effect: the effect type', example: rack_coulomb}
        parameter:
          type: string
          description: 'kind parameter: the parameter address'
          example: lugre_worm.F_C
        channel: {type: string, description: 'sensor effects: the channel, e.g. T_tb'}
        params:
          type: object
          additionalProperties: {type: number}
          description: fitted values by bare name, SI (motor_cogging also N)
          example: {F: 52.2}
        units:
          type: object
          additionalProperties: {type: string}
          example: {F: N}
        explained:
          type: number
          description: share (0..1) of the deviation (chi2 excess over the noise) it removes alone
        residual_ratio:
          type: number
          description: residual RMS / noise with it applied, pooled over the channels (1 = at the noise)
        description:
          type: string
          example: rack_coulomb (F = 52.2 N) explains 100 % of the deviation, residual 1x the noise

    Verdict:
      type: object
      description: the check result, as stored and as repeated for an idempotent retry
      required: [id, verdict, test, message, violations, metrics, probable_causes, serial, station,
                 line, profile, profile_version, measured_at, received_at, attempt, retest]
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
        probable_causes:
          type: array
          description: |
            fail only (pass and invalid: always []): the library effects or parameter drifts
            that best explain the unit's deviation from its benchmark, best first (at most 3),
            from a screening of the model library on the unit's own trace within the daemon's
            cause_budget (default 1 s); the banded parameters compete as candidates. Empty for a
            failed unit when nothing explains at least 25 % of the deviation. The message leads
            with the first. Results stored before this field existed have none.
          items: {$ref: '#/components/schemas/ProbableCause'}
        probable_cause_search:
          type: object
          description: |
            fail only. How the search went: bounded by work (`max_evaluations`, the profile's
            `probable_causes.max_evaluations`), so the same trace gets the same causes on any
            machine; `partial` only when the wall-clock guard (`guard_s`, the daemon's
            `cause_budget`) stopped it first
          properties:
            evaluations: {type: integer, description: model evaluations used}
            max_evaluations: {type: integer}
            partial: {type: boolean}
            candidates: {type: integer, description: effects and parameters in the library}
            screened: {type: integer}
            refined: {type: integer}
            guard_s: {type: number}
        metrics:
          type: object
          additionalProperties: true
          description: |
            every computed metric, SI: rms, max, lag (per channel), envelope (samples_outside per
            channel), theta_sw_final, T_tb_peak, T_tb_peak_time, parameters (per banded
            parameter: method, value, nominal, std_error, identifiable, unit). `method` is
            `linear` (one Gauss-Newton step on the prepared sensitivities) or `fit` (the full
            fit, run only for an estimate near or outside a limit or one the linear step cannot
            be trusted for; then also `linear` {value, std_error} and `escalated`, the reason);
            docs/check.md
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

    EnvelopeView:
      type: object
      required: [id, serial, station, line, test, profile, profile_version, measured_at, units, t,
                 channels, judged, verdict, message, violations, parameters, consistent]
      properties:
        id: {type: integer}
        serial: {type: string}
        station: {type: string}
        line: {type: string}
        test: {type: string}
        profile: {type: string, description: the profile it was checked against}
        profile_version: {type: integer, description: the version it was checked against}
        measured_at: {type: string, format: date-time}
        units: {type: string, enum: [SI]}
        t:
          type: array
          items: {type: number}
          description: '[s] the check''s grid (the trace''s times clamped into [0, duration])'
        channels:
          type: object
          description: compared channel -> its view, e.g. T_tb, theta_sw
          additionalProperties: {$ref: '#/components/schemas/EnvelopeChannel'}
        judged:
          type: boolean
          description: false for an `invalid` unit, whose check judged no envelope
        input_mismatch:
          type: string
          description: when not judged, why (the stored message)
        verdict: {type: string, enum: [pass, fail, invalid], description: the stored one}
        message: {type: string, description: the stored verdict's sentence}
        violations:
          type: array
          description: the stored result's, in words
          items: {$ref: '#/components/schemas/Violation'}
        parameters:
          type: object
          description: |
            banded parameter -> the stored identification (`metrics.parameters.NAME`: method,
            value, nominal, std_error, identifiable, unit, ...) with its limits `lower`,
            `upper` and `inside`; `value` and `inside` are null for an invalid unit
          additionalProperties:
            type: object
            required: [value, nominal, unit, lower, upper, inside]
            properties:
              value: {type: number, nullable: true}
              nominal: {type: number}
              unit: {type: string}
              lower: {type: number}
              upper: {type: number}
              inside: {type: boolean, nullable: true}
        consistent:
          type: boolean
          description: |
            every shown channel's samples_outside equals the stored metrics.envelope.CH
            (and a channel is judged now exactly when it was then); a version is immutable, so
            false means the check itself changed since (another epsqc). The verdict stands as
            stored
        inconsistency: {type: string, description: 'when not consistent: which channels differ'}

    EnvelopeChannel:
      type: object
      required: [unit, measured, bench, residual, band, lower, upper, outside, samples_outside]
      properties:
        unit: {type: string, description: its SI unit, example: 'N*m'}
        measured: {type: array, items: {type: number}, description: one per t}
        bench: {type: array, items: {type: number}, description: the benchmark response}
        residual: {type: array, items: {type: number}, description: measured − bench}
        band:
          type: object
          nullable: true
          description: the channel's envelope band (null without one)
          properties:
            abs: {type: number}
            rel: {type: number}
            windows:
              type: array
              items:
                type: object
                properties:
                  from: {type: number, description: '[s]'}
                  to: {type: number, description: '[s] (exclusive)'}
                  abs: {type: number}
                  rel: {type: number}
        lower:
          type: array
          nullable: true
          items: {type: number}
          description: bench − (abs + rel·|bench|) of the window at each t; null without a band
        upper:
          type: array
          nullable: true
          items: {type: number}
          description: bench + (abs + rel·|bench|); null without a band
        outside:
          type: array
          items: {type: integer}
          description: |
            ascending indices into t of the samples with |residual| > abs + rel·|bench| (the
            ones the verdict counted); empty without a band
        samples_outside: {type: integer}

    UnitSummary:
      type: object
      description: a unit's verdict over its test plan and how it came about
      properties:
        verdict: {type: string, enum: [pass, fail, invalid, incomplete]}
        test_plan:
          type: array
          items: {type: string}
        missing:
          type: array
          description: required tests without a result
          items: {type: string}
        deciding_test:
          type: string
          nullable: true
          description: the first required test (plan order) whose last result failed, or is invalid
        first_pass: {type: boolean, description: every required test passed at its first attempt}
        retested: {type: boolean, description: some test has more than one result}
        tests:
          type: array
          items:
            type: object
            properties:
              test: {type: string}
              required: {type: boolean}
              attempts: {type: integer}
              first_verdict: {type: string, nullable: true}
              last_verdict: {type: string, nullable: true}
              last_measurement_id: {type: integer, nullable: true}

    Unit:
      type: object
      required: [serial, verdict, tests, probable_causes, measurements]
      properties:
        serial: {type: string}
        verdict: {type: string, enum: [pass, fail, invalid, incomplete]}
        unit: {$ref: '#/components/schemas/UnitSummary'}
        probable_causes:
          type: array
          description: the unit's, from all its tests' traces (empty when none was searched)
          items: {type: object}
        cause_search:
          type: object
          nullable: true
          description: how the unit's causes were searched (`measurements`, `tests`, `partial`, ...)
        tests:
          type: object
          description: |
            test -> its attempts, whether the plan requires it and its last measurement
            (null for a required test not run yet)
          additionalProperties:
            type: object
            properties:
              attempts: {type: integer}
              required: {type: boolean}
              last:
                allOf: [{$ref: '#/components/schemas/MeasurementRow'}]
                nullable: true
        measurements:
          type: array
          items: {$ref: '#/components/schemas/MeasurementRow'}

    UnitSearchRow:
      allOf:
        - $ref: '#/components/schemas/MeasurementRow'
        - type: object
          required: [attempt, retest, message, top_violation, probable_cause, unit_verdict]
          properties:
            unit_verdict:
              type: string
              nullable: true
              enum: [pass, fail, invalid, incomplete, null]
              description: the unit's verdict over its test plan now (beside this result's)
            attempt:
              type: integer
              minimum: 1
              description: |
                its number among the measurements of its serial and test, in the order they
                were stored (as the station was told)
            retest: {type: boolean, description: attempt > 1}
            message:
              type: string
              nullable: true
              description: the stored answer's one-line `message`
            top_violation:
              type: string
              nullable: true
              description: the first violation's `message` (null when none)
            probable_cause:
              type: string
              nullable: true
              description: the first probable cause's `description` (null when none)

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
        version: {$ref: '#/components/schemas/VersionNumber'}
        document:
          allOf:
            - $ref: '#/components/schemas/ProfileDocument'
          description: a draft, validated as an import is; wins over `version` when both are given
        from: {type: string, format: date-time, description: 'measured at or after (with a zone)'}
        to: {type: string, format: date-time, description: 'measured before (with a zone)'}
        line: {type: string, description: a string; another JSON type is 422}
        test: {type: string, description: a string; another JSON type is 422}
        deadline:
          type: number
          exclusiveMinimum: true
          minimum: 0
          maximum: 600
          default: 300
          description: >-
            seconds from when the job starts; past it the job fails with deadline_exceeded,
            saying how far it got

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
        version:
          allOf:
            - $ref: '#/components/schemas/VersionNumber'
          description: default the active version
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
        deadline:
          type: number
          minimum: 0
          exclusiveMinimum: true
          maximum: 600
          description: >-
            wall-clock limit of the job in seconds from when it starts running (default: compare
            60, diagnose 30, fit 120). A diagnosis then answers the best found so far with
            "partial": true and "not_tried" naming what was left out; a compare or fit fails
            with deadline_exceeded. 422 (field deadline) outside (0, 600].

    TeachInRequest:
      type: object
      required: [test]
      description: |
        name the known-good units by `measurement_ids` or `serials` (with both, a measurement
        must match both): stored measurements of this profile and test, at least 5, at most
        1000; ids or serials that name no such measurement are ignored
      properties:
        test: {type: string, example: pulse, description: the test whose bands are taught}
        measurement_ids:
          type: array
          items: {type: integer}
        serials:
          type: array
          items: {type: string}
        k:
          type: number
          exclusiveMinimum: true
          minimum: 0
          default: 4
          description: band = mean + k sigma of the good units
        window:
          type: number
          exclusiveMinimum: true
          minimum: 0
          default: 0.1
          description: envelope time window [s]
        version:
          allOf:
            - $ref: '#/components/schemas/VersionNumber'
          description: the base version (its model and other tests are kept); default the active one
        activate: {type: boolean, default: false, description: activate the new version at once}
        comment:
          type: string
          maxLength: 1000
          description: stored with the version, one line (a tab is allowed); default
            "teach-in of test 'T' from N units"

    TeachInCreated:
      type: object
      required: [profile, version, based_on, active, units, teach_in]
      properties:
        profile: {type: string}
        version: {type: integer, description: the new version}
        based_on: {type: integer, description: the base version}
        active: {type: boolean}
        units: {type: integer, description: how many measurements were taught from}
        teach_in: {$ref: '#/components/schemas/TeachInResult'}

    TeachInResult:
      type: object
      description: TeachInToJson (core/eol/teach_in.cpp), as `epsqc teach-in --json`
      required: [test, units, bands, limits, warnings]
      properties:
        test: {type: string}
        units: {type: integer}
        bands:
          type: object
          additionalProperties: true
          description: the new `tests.TEST.bands` (envelope, metrics, parameters; docs/check.md)
        limits:
          type: array
          description: how each band item was chosen
          items:
            type: object
            required: [item, unit, mean, sigma, upper, minimum_governed]
            properties:
              item:
                type: string
                example: metrics.rms.T_tb
                description: '"envelope.T_tb.windows[3]", "metrics.rms.T_tb", "parameters.lugre_worm.F_C"'
              unit: {type: string, example: N*m}
              mean:
                type: number
                description: |
                  mean over the units of what the limit is taught from (for an envelope window
                  the |mean deviation| at its governing sample; for rms the excess over the noise)
              sigma: {type: number, description: its sample standard deviation (N - 1)}
              lower: {type: number, description: two-sided items only}
              upper: {type: number, description: 'the limit (envelope: abs)'}
              minimum_governed:
                type: boolean
                description: the minimum width, not the spread, set the limit
              noise: {type: number, description: 'rms items only: the sensor noise added in quadrature'}
        warnings:
          type: array
          items: {type: string}
          description: e.g. a per-unit fit that did not converge

    ShiftCounts:
      type: object
      description: the counts of docs/shift-reports.md "Definitions", over the shift or a breakdown
      required: [tested, passed, failed, invalid, incomplete, first_pass, first_pass_yield,
                 final_yield, passed_after_retest, results, results_by_verdict, retests]
      properties:
        tested: {type: integer, description: units (distinct serials) with a result in the shift}
        passed: {type: integer, description: 'units whose unit verdict at the shift''s end is pass'}
        failed: {type: integer}
        invalid: {type: integer}
        incomplete: {type: integer, description: units with a required test without a result}
        first_pass: {type: integer, description: units whose every required test passed at its first attempt}
        first_pass_yield:
          type: number
          minimum: 0
          maximum: 1
          description: first_pass / tested (0 when nothing was tested)
        final_yield: {type: number, minimum: 0, maximum: 1, description: passed / tested}
        passed_after_retest: {type: integer}
        results: {type: integer}
        results_by_verdict: {$ref: '#/components/schemas/VerdictCounts'}
        retests:
          type: object
          required: [serials, extra_results]
          properties:
            serials: {type: integer, description: units with a retest in the shift}
            extra_results: {type: integer, description: those retests (another result of a test the unit had run)}

    ShiftRef:
      type: object
      required: [date, shift]
      properties:
        date: {type: string, format: date}
        shift: {type: string}

    ShiftReport:
      description: "schema `epsqc.shift_report/2` (docs/shift-reports.md): counts units by their unit verdict"
      allOf:
        - $ref: '#/components/schemas/ShiftCounts'
        - type: object
          required: [schema, date, shift, line, time_zone, shift_start, shift_end, from, to,
                     from_local, to_local, duration_s, nominal_duration_s, generated_at,
                     complete, first_result_at, last_result_at, hourly, lines, stations, tests,
                     failure_reasons, failure_reasons_omitted, not_passed, previous, next, notes]
          properties:
            schema: {type: string, enum: [epsqc.shift_report/2]}
            test_plan:
              type: array
              description: the tests of the units' plans, in plan order
              items: {type: string}
            date: {type: string, format: date, example: '2026-12-14'}
            shift: {type: string, example: A}
            line: {type: string, nullable: true, description: null for all lines}
            time_zone: {type: string, example: Europe/Berlin}
            shift_start: {type: string, example: '06:00'}
            shift_end: {type: string, example: '14:00'}
            from: {type: string, format: date-time, example: '2026-12-14T05:00:00Z'}
            to: {type: string, format: date-time}
            from_local: {type: string, example: '2026-12-14T06:00:00+01:00'}
            to_local: {type: string}
            duration_s: {type: integer, description: differs from nominal_duration_s on a DST night}
            nominal_duration_s: {type: integer}
            generated_at: {type: string, format: date-time, nullable: true}
            complete:
              type: boolean
              nullable: true
              description: false while the shift is still running
            first_result_at: {type: string, format: date-time, nullable: true}
            last_result_at: {type: string, format: date-time, nullable: true}
            hourly:
              type: array
              items:
                type: object
                properties:
                  from: {type: string, format: date-time}
                  from_local: {type: string}
                  label: {type: string, example: '06:00'}
                  results: {type: integer}
                  results_by_verdict: {$ref: '#/components/schemas/VerdictCounts'}
                  units_started: {type: integer}
                  first_pass: {type: integer}
                  first_pass_yield:
                    type: number
                    nullable: true
                    description: null when no unit was first tested in that hour
            lines:
              type: array
              items:
                allOf:
                  - $ref: '#/components/schemas/ShiftCounts'
                  - type: object
                    properties:
                      line: {type: string}
            stations:
              type: array
              items:
                allOf:
                  - $ref: '#/components/schemas/ShiftCounts'
                  - type: object
                    properties:
                      station: {type: string}
                      line: {type: string}
            tests:
              type: array
              items:
                allOf:
                  - $ref: '#/components/schemas/ShiftCounts'
                  - type: object
                    properties:
                      test: {type: string}
            failure_reasons:
              type: array
              description: |
                the bands the failed units' failed tests violated, by (kind, name), one count
                per unit, most frequent first (top 10)
              items:
                type: object
                properties:
                  kind: {type: string, example: envelope}
                  name: {type: string, example: T_tb}
                  units: {type: integer}
                  tests:
                    type: array
                    items: {type: string}
                  stations:
                    type: array
                    items: {type: string}
                  example: {type: string, description: the latest message}
            probable_causes:
              type: object
              description: |
                failed units by their top probable cause (a Pareto), most frequent first: the
                unit's own from all its tests' traces, else its failed test's; a failed unit
                without one counts as "no probable cause found"
              properties:
                failed_units: {type: integer}
                causes:
                  type: array
                  items:
                    type: object
                    properties:
                      cause:
                        type: string
                        description: effect type (sensor effects with @channel), parameter address, or "no probable cause found"
                        example: rack_coulomb
                      kind: {type: string, enum: [effect, parameter], nullable: true}
                      units: {type: integer}
                      from_all_tests: {type: integer, description: 'of those, units whose cause came from all their tests'' traces'}
                      share: {type: number, description: units / failed_units}
                      cumulative_share: {type: number}
                      bands:
                        type: array
                        description: the bands these units failed, one count per unit and band
                        items:
                          type: object
                          properties:
                            kind: {type: string}
                            name: {type: string}
                            units: {type: integer}
                      example: {type: string, description: the latest cause's description}
            failure_reasons_omitted: {type: integer}
            not_passed:
              type: array
              description: units whose unit verdict is not pass, in the order of their last result
              items:
                type: object
                properties:
                  serial: {type: string}
                  verdict: {type: string, enum: [fail, invalid, incomplete]}
                  missing:
                    type: array
                    items: {type: string}
                  at: {type: string, format: date-time}
                  at_local: {type: string}
                  station: {type: string}
                  line: {type: string}
                  test: {type: string}
                  measurement_id: {type: integer}
                  results: {type: integer}
                  violations: {type: integer}
                  message: {type: string, description: 'its first violation, or the invalid reason'}
            previous: {$ref: '#/components/schemas/ShiftRef'}
            next: {$ref: '#/components/schemas/ShiftRef'}
            notes:
              type: array
              items: {type: string}

    LabJob:
      type: object
      description: |
        A job as stored in the database: every daemon on the store answers about it, and
        whichever daemon's worker claims it runs it (docs/http-api.md "Lab jobs").
      required: [id, kind, state, progress, progress_text, owner, profile, profile_version,
                 created_at, applied_version, attempts]
      properties:
        id: {type: integer}
        kind: {type: string, enum: [compare, diagnose, fit, reevaluate]}
        state: {type: string, enum: [queued, running, done, failed, cancelled]}
        progress: {type: number, minimum: 0, maximum: 1}
        progress_text: {type: string, example: 'candidate 7 of 23 (rack_backlash), best so far: rack_backlash'}
        owner: {type: string}
        profile: {type: string}
        profile_version: {type: integer, nullable: true, description: "null: a re-evaluation of a document draft"}
        measurement_ids:
          type: array
          items: {type: integer}
          description: compare, diagnose, fit
        measurements: {type: integer, description: 'reevaluate: how many it re-checks'}
        draft:
          description: 'reevaluate: the version number, or "document"'
          oneOf:
            - {type: integer}
            - {type: string, enum: [document]}
        created_at: {type: string, format: date-time}
        started_at: {type: string, format: date-time}
        finished_at: {type: string, format: date-time}
        free:
          type: array
          items: {type: string}
        error:
          type: object
          properties:
            code:
              type: string
              enum: [invalid_input, numerical_failure, deadline_exceeded, storage_unavailable,
                     worker_lost, internal, cancelled]
            message: {type: string}
        deadline_seconds: {type: number}
        cancel_requested_by:
          type: string
          description: running and told to stop (DELETE) by this actor; it ends cancelled
        applied_version: {type: integer, nullable: true}
        attempts:
          type: integer
          minimum: 0
          description: |
            how often a worker started it: 2 or more when its first worker was lost (its daemon
            killed) and another took it after the 10 s lease; after 3 it fails `worker_lost`
        result:
          type: object
          additionalProperties: true
          description: |
            when done (GET /api/v1/lab/jobs/{id} only): the lab's JSON - compare (schema
            epsqc.compare/1), diagnose (verdict, noise, baseline, candidates, ...: interface.md)
            or fit; see docs/model-lab.md

    LabOverlay:
      type: object
      required: [job, kind, profile, profile_version, after_model, after_error, max_points,
                 decimation, measurement_ids, left_out, runs]
      properties:
        job: {type: integer}
        kind: {type: string, enum: [compare, diagnose, fit]}
        profile: {type: string}
        profile_version: {type: integer}
        after_model:
          type: object
          nullable: true
          description: the changed model `after` shows; null for a compare job (or a diagnosis without candidates)
          properties:
            candidate: {type: integer, nullable: true, description: 'diagnose: its index; fit: null'}
            change: {type: string, example: 'added rack_coulomb (F = 40.01 N)'}
            stage: {type: string, nullable: true, enum: [fitted, screened], description: 'diagnose only'}
            decisive: {type: boolean, nullable: true, description: 'diagnose only: apply needs no force'}
        after_error:
          type: string
          nullable: true
          description: why every `after` is null although there is a changed model (it diverges)
        max_points: {type: integer, example: 4000, description: most samples of one series}
        decimation: {type: string, enum: [uniform], description: how a longer run is thinned}
        measurement_ids:
          type: array
          items: {type: integer}
          description: the runs shown, in the job's order
        left_out:
          type: array
          items: {type: integer}
          description: the job's other runs, not shown
        runs:
          type: array
          items: {$ref: '#/components/schemas/LabOverlayRun'}
    LabOverlayRun:
      type: object
      required: [measurement_id, serial, source, test, samples, points, t, channels]
      properties:
        measurement_id: {type: integer}
        serial: {type: string, nullable: true}
        source: {type: string, example: measurement 12}
        test: {type: string, example: pulse}
        samples: {type: integer, description: of the whole run}
        points: {type: integer, description: 'in every series below: min(samples, max_points)'}
        t:
          type: array
          items: {type: number}
          description: '[s] the kept sample times'
        channels:
          type: object
          description: by channel name (T_tb, theta_sw, ...)
          additionalProperties:
            type: object
            required: [unit, noise, measured, before, after, rms_before, rms_after]
            properties:
              unit: {type: string, example: 'N*m', description: SI unit of the channel}
              noise: {type: number, description: the lab's noise estimate of the channel, over all the job's runs}
              measured: {type: array, items: {type: number}}
              before: {type: array, items: {type: number}, description: the job's profile model}
              after:
                type: array
                nullable: true
                items: {type: number}
                description: the changed model; null without one
              rms_before: {type: number, description: 'RMS of measured - before over all samples [unit]'}
              rms_after: {type: number, nullable: true, description: 'RMS of measured - after over all samples [unit]'}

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

    SpcChart:
      type: object
      description: every number SI, in `unit` (docs/spc.md)
      required: [station, metric, test, test_default, test_default_reason, test_plan, line, unit,
                 period, limit, matched, truncated, n, reason, skipped, chart, rule_set, rules,
                 rules_evaluated, rules_reason, violations, capability, spec, points,
                 metrics_available, tests_available]
      properties:
        station: {type: string}
        metric: {type: string}
        test:
          type: string
          nullable: true
          description: the test charted (null only if the station has no result in the period)
        test_default:
          type: boolean
          description: the query named no test; `test` is the default
        test_default_reason:
          type: string
          nullable: true
          description: which test the default is and why, in words (null if the query named one)
          example: >-
            no test was chosen: 'pulse' is the first test of the test plan of sp-eps-paper v1,
            the profile version of the station's newest result in the period
        test_plan: {$ref: '#/components/schemas/SpcTestPlan'}
        line: {type: string, nullable: true}
        unit: {type: string, nullable: true, example: N*m}
        period:
          type: object
          properties:
            from: {type: string, format: date-time}
            to: {type: string, format: date-time}
        limit: {type: integer}
        matched: {type: integer, description: values of the metric in the period}
        truncated: {type: boolean, description: matched > n (only the newest `limit` charted)}
        n: {type: integer, description: points charted}
        reason: {type: string, nullable: true, description: why there are no points}
        skipped:
          type: object
          properties:
            invalid: {type: integer}
            without_value: {type: integer}
            not_identifiable: {type: integer}
        chart:
          type: object
          properties:
            individuals:
              type: object
              nullable: true
              properties:
                centre: {type: number}
                sigma: {type: number, description: MRbar / d2}
                ucl: {type: number}
                lcl: {type: number}
                zones:
                  type: object
                  properties:
                    sigma1: {type: array, items: {type: number}, minItems: 2, maxItems: 2}
                    sigma2: {type: array, items: {type: number}, minItems: 2, maxItems: 2}
            moving_range:
              type: object
              nullable: true
              properties:
                centre: {type: number, description: MRbar}
                ucl: {type: number, description: D4 MRbar}
                lcl: {type: number, enum: [0]}
            d2: {type: number, enum: [1.128]}
            D4: {type: number, enum: [3.267]}
            baseline: {type: integer, nullable: true}
            from_points: {type: integer}
            reason: {type: string, nullable: true}
        rule_set: {type: string, enum: [nelson, western_electric]}
        rules:
          type: array
          items:
            type: object
            properties:
              rule: {type: string, example: N2}
              number: {type: integer}
              name: {type: string}
              description: {type: string}
              nelson: {type: string, nullable: true, description: a WE rule's Nelson counterpart}
        rules_evaluated: {type: boolean}
        rules_reason: {type: string, nullable: true}
        violations:
          type: array
          items:
            type: object
            properties:
              rule: {type: string, description: 'N1..N8, WE1..WE4, or MR (a moving range above its UCL)'}
              name: {type: string}
              description: {type: string}
              points: {type: array, items: {type: integer}, description: the completing points}
              runs:
                type: array
                items:
                  type: object
                  properties:
                    first: {type: integer}
                    last: {type: integer}
        capability:
          type: object
          properties:
            lsl: {type: number, nullable: true}
            usl: {type: number, nullable: true}
            mean: {type: number, nullable: true}
            sigma_within: {type: number, nullable: true}
            sigma_overall: {type: number, nullable: true}
            cp: {type: number, nullable: true}
            cpk: {type: number, nullable: true}
            cpu: {type: number, nullable: true}
            cpl: {type: number, nullable: true}
            pp: {type: number, nullable: true}
            ppk: {type: number, nullable: true}
            ppu: {type: number, nullable: true}
            ppl: {type: number, nullable: true}
            reasons:
              type: object
              additionalProperties: {type: string}
              description: why an index is null, by its key
        spec:
          type: object
          properties:
            lsl: {type: number, nullable: true}
            usl: {type: number, nullable: true}
            one_sided: {type: boolean}
            source: {type: string, nullable: true, example: tests.pulse.bands.metrics.rms.T_tb}
            problem: {type: string, nullable: true}
            limits_changed: {type: boolean}
            versions:
              type: array
              items:
                type: object
                properties:
                  profile_version_id: {type: integer}
                  profile: {type: string, nullable: true}
                  version: {type: integer, nullable: true}
                  lsl: {type: number, nullable: true}
                  usl: {type: number, nullable: true}
                  source: {type: string, nullable: true}
                  points: {type: integer}
                  first_index: {type: integer}
                  last_index: {type: integer}
        points:
          type: array
          items:
            type: object
            properties:
              index: {type: integer}
              measurement_id: {type: integer}
              serial: {type: string}
              line: {type: string}
              measured_at: {type: string, format: date-time}
              verdict: {type: string, enum: [pass, fail]}
              profile_version_id: {type: integer}
              value: {type: number}
              moving_range: {type: number, nullable: true}
              flags:
                type: array
                items:
                  type: object
                  properties:
                    rule: {type: string}
                    first: {type: integer}
        metrics_available: {type: array, items: {type: string}}
        tests_available: {type: array, items: {type: string}}

    SpcTestPlan:
      type: object
      nullable: true
      description: |
        the test plan of the profile version the station's newest pass/fail result of the period
        was checked against (null without one)
      properties:
        profile_version_id: {type: integer}
        profile: {type: string}
        version: {type: integer}
        tests: {type: array, items: {type: string}, example: [pulse, chirp]}

    SpcMetrics:
      type: object
      required: [from, to, line, stations, truncated]
      properties:
        from: {type: string, format: date-time}
        to: {type: string, format: date-time}
        line: {type: string, nullable: true}
        truncated: {type: boolean}
        stations:
          type: array
          items:
            type: object
            properties:
              station: {type: string}
              metrics: {type: array, items: {type: string}}
              test_plan: {$ref: '#/components/schemas/SpcTestPlan'}
              default_test:
                type: string
                nullable: true
                description: |
                  the test GET /api/v1/spc charts without `test`: the first test of `test_plan`
                  whose results carry metrics (else the first such test by name)
              tests:
                type: array
                items:
                  type: object
                  properties:
                    test: {type: string}
                    results: {type: integer, description: pass and fail}
                    invalid: {type: integer}
                    profile_version_ids: {type: array, items: {type: integer}}
                    first_measured_at: {type: string, format: date-time, nullable: true}
                    last_measured_at: {type: string, format: date-time, nullable: true}
                    metrics: {type: array, items: {type: string}}
