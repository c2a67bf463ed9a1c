openapi: 3.1.0
info:
  title: catapult
  version: 0.1.0
  summary: Design optimisation of pneumatic UAV catapults with a pneumatic end-of-stroke damper.
  description: |
    Submit catapult cases and optimisation studies; workers run the coupled solver and
    every run and result is kept in SQLite. SI units, absolute pressures.

    Errors are RFC 9457 `application/problem+json`; a 422 lists one entry per offending
    field path (`valves.rv1.diameter`; inside a study document prefixed `case.`).
    When the service has a bearer token (`CATAPULT_TOKEN`), every POST needs
    `Authorization: Bearer <token>`; reads stay open.
  license:
    name: MIT
servers:
  - url: http://127.0.0.1:8080
security:
  - {}
  - bearer: []
tags:
  - name: cases
  - name: studies
  - name: system
paths:
  /healthz:
    get:
      tags: [system]
      operationId: health
      summary: Liveness and queue depth
      responses:
        "403": { $ref: "#/components/responses/Forbidden" }
        "200":
          description: The service is up.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Health" }
  /api/v1/example:
    get:
      tags: [system]
      operationId: example
      summary: The reference case document
      responses:
        "403": { $ref: "#/components/responses/Forbidden" }
        "200":
          description: The paper-like reference case.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Case" }
  /api/v1/cases:
    post:
      tags: [cases]
      operationId: submitCase
      summary: Submit a case
      description: |
        Queues the case. An identical case (same canonical hash, which includes the
        fidelity) already computed gets a new record that is `succeeded` at once.
      security:
        - {}
        - bearer: []
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/Case" }
      responses:
        "403": { $ref: "#/components/responses/Forbidden" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "202":
          description: Accepted.
          headers:
            Location:
              description: "`/api/v1/cases/{id}`"
              schema: { type: string }
          content:
            application/json:
              schema: { $ref: "#/components/schemas/CaseAccepted" }
          links:
            GetCase: { operationId: getCase, parameters: { id: "$response.body#/id" } }
            GetCaseSeries: { operationId: getCaseSeries, parameters: { id: "$response.body#/id" } }
            GetCaseFrames: { operationId: getCaseFrames, parameters: { id: "$response.body#/id" } }
            CancelCase: { operationId: cancelCase, parameters: { id: "$response.body#/id" } }
        "400": { $ref: "#/components/responses/MalformedJson" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "413": { $ref: "#/components/responses/PayloadTooLarge" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/QueueFull" }
        "503": { $ref: "#/components/responses/Unavailable" }
    get:
      tags: [cases]
      operationId: listCases
      summary: List cases, newest first
      parameters:
        - $ref: "#/components/parameters/Status"
        - $ref: "#/components/parameters/Limit"
        - $ref: "#/components/parameters/Offset"
      responses:
        "403": { $ref: "#/components/responses/Forbidden" }
        "200":
          description: A page of cases.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/CaseList" }
        "400": { $ref: "#/components/responses/BadRequest" }
  /api/v1/cases/{id}:
    get:
      tags: [cases]
      operationId: getCase
      summary: A case with its document and result
      parameters: [{ $ref: "#/components/parameters/Id" }]
      responses:
        "403": { $ref: "#/components/responses/Forbidden" }
        "200":
          description: The case.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/CaseDetail" }
        "404": { $ref: "#/components/responses/NotFound" }
  /api/v1/cases/{id}/cancel:
    post:
      tags: [cases]
      operationId: cancelCase
      summary: Cancel a queued or running case
      security:
        - {}
        - bearer: []
      parameters: [{ $ref: "#/components/parameters/Id" }]
      responses:
        "403": { $ref: "#/components/responses/Forbidden" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "200":
          description: Cancelled.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/CaseSummary" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
  /api/v1/cases/{id}/series:
    get:
      tags: [cases]
      operationId: getCaseSeries
      summary: The time series of a succeeded case (JSON columns or CSV)
      parameters:
        - { $ref: "#/components/parameters/Id" }
        - name: format
          in: query
          required: false
          description: "`csv` for CSV (as does `Accept: text/csv`); default JSON."
          schema: { type: string, enum: [json, csv] }
      responses:
        "403": { $ref: "#/components/responses/Forbidden" }
        "200":
          description: >-
            The series. It is stored zstd-compressed: JSON goes out as stored, with
            `Content-Encoding: zstd`, to a client whose `Accept-Encoding` takes `zstd`,
            and decompressed to any other (CSV is never compressed). A case whose
            result a study stored as a lumped evaluation (results only) is run again for
            its series on the first request, the same run to the bit, and the series is
            stored then.
          headers:
            Content-Encoding:
              description: "`zstd` when the request's `Accept-Encoding` takes it (JSON only)."
              schema: { type: string, enum: [zstd] }
            Vary:
              schema: { type: string }
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Series" }
            text/csv:
              schema:
                type: string
                description: "Header `t,x,v,a_cart_g,p_drive,p_cushion,p_receiver,f_supply,f_rv1,f_rv2,T_drive,T_cushion,…` then one row per sample."
        "400": { $ref: "#/components/responses/BadRequest" }
        "404": { $ref: "#/components/responses/NotFound" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /api/v1/cases/{id}/frames:
    get:
      tags: [cases]
      operationId: getCaseFrames
      summary: Field frames of a succeeded axisymmetric case
      parameters:
        - { $ref: "#/components/parameters/Id" }
        - name: every
          in: query
          required: false
          description: >-
            Keep every N-th frame and the last one (default 1: all). The frames stream
            one by one; a selection larger than the service's `max_response_bytes` gets
            400 naming the `every` that fits.
          schema: { type: integer, minimum: 1, default: 1 }
      responses:
        "403": { $ref: "#/components/responses/Forbidden" }
        "200":
          description: The frames.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/FieldFrames" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "404": { $ref: "#/components/responses/NotFound" }
  /api/v1/preview:
    post:
      tags: [cases]
      operationId: preview
      summary: Run a lumped case at once, for the live bench (nothing queued or stored)
      description: |
        Validates the case as `POST /api/v1/cases` does, runs it with the lumped model on
        a blocking thread and answers its metrics, verdicts, events and a series of at
        most `rows` (≤ 1000) rows in single precision (sampled at `series_interval`,
        coarser than the case's when needed, and thinned with the rows at events kept).
        The metrics are those `catapult run` gives for the same case.

        Limits: `solver.fidelity` must be `lumped`; `solver.t_end` ≤ 2 s (or the
        service's `max_t_end`, if lower); at most `--max-previews` previews are computed
        at once (429 beyond it, at once, with `Retry-After`); a preview that runs past
        10 s is stopped and answered 422.
      security:
        - {}
        - bearer: []
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/PreviewRequest" }
      responses:
        "200":
          description: The nominal run.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Preview" }
        "400": { $ref: "#/components/responses/MalformedJson" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "413": { $ref: "#/components/responses/PayloadTooLarge" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/Busy" }
        "503": { $ref: "#/components/responses/Unavailable" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
  /api/v1/studies:
    post:
      tags: [studies]
      operationId: submitStudy
      summary: Submit an optimisation study
      security:
        - {}
        - bearer: []
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/Study" }
      responses:
        "403": { $ref: "#/components/responses/Forbidden" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "202":
          description: Accepted.
          headers:
            Location:
              description: "`/api/v1/studies/{id}`"
              schema: { type: string }
          content:
            application/json:
              schema: { $ref: "#/components/schemas/StudyAccepted" }
          links:
            GetStudy: { operationId: getStudy, parameters: { id: "$response.body#/id" } }
            ListEvaluations: { operationId: listEvaluations, parameters: { id: "$response.body#/id" } }
            CancelStudy: { operationId: cancelStudy, parameters: { id: "$response.body#/id" } }
        "400": { $ref: "#/components/responses/MalformedJson" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "413": { $ref: "#/components/responses/PayloadTooLarge" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/QueueFull" }
        "503": { $ref: "#/components/responses/Unavailable" }
    get:
      tags: [studies]
      operationId: listStudies
      summary: List studies, newest first
      parameters:
        - $ref: "#/components/parameters/Status"
        - $ref: "#/components/parameters/Limit"
        - $ref: "#/components/parameters/Offset"
      responses:
        "403": { $ref: "#/components/responses/Forbidden" }
        "200":
          description: A page of studies.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/StudyList" }
        "400": { $ref: "#/components/responses/BadRequest" }
  /api/v1/studies/{id}:
    get:
      tags: [studies]
      operationId: getStudy
      summary: A study with its document and result
      parameters: [{ $ref: "#/components/parameters/Id" }]
      responses:
        "403": { $ref: "#/components/responses/Forbidden" }
        "200":
          description: The study; while running, `best` is the best feasible design so far.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/StudyDetail" }
        "404": { $ref: "#/components/responses/NotFound" }
  /api/v1/studies/{id}/evaluations:
    get:
      tags: [studies]
      operationId: listEvaluations
      summary: Evaluations of a study, by index
      parameters:
        - { $ref: "#/components/parameters/Id" }
        - name: after
          in: query
          required: false
          description: Only evaluations with index > after.
          schema: { type: integer, format: int64 }
      responses:
        "403": { $ref: "#/components/responses/Forbidden" }
        "200":
          description: The evaluations.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/EvaluationList" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "404": { $ref: "#/components/responses/NotFound" }
  /api/v1/studies/{id}/cancel:
    post:
      tags: [studies]
      operationId: cancelStudy
      summary: Cancel a queued or running study
      security:
        - {}
        - bearer: []
      parameters: [{ $ref: "#/components/parameters/Id" }]
      responses:
        "403": { $ref: "#/components/responses/Forbidden" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "200":
          description: Cancelled.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/StudySummary" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
  /api/v1/robustness:
    post:
      tags: [studies]
      operationId: checkRobustness
      summary: Check one design over a robustness block
      description: >-
        Runs the case in every scenario of the block (the nominal point first, then the
        corners and/or Latin-hypercube points; in parallel on the workers and through the
        result cache) and judges each constraint by its worst scenario. Answers when every
        scenario has run.
      security:
        - {}
        - bearer: []
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/RobustnessRequest" }
      responses:
        "200":
          description: The check.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/RobustCheck" }
        "400": { $ref: "#/components/responses/MalformedJson" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "413": { $ref: "#/components/responses/PayloadTooLarge" }
        "422": { $ref: "#/components/responses/Invalid" }
        "503": { $ref: "#/components/responses/Unavailable" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
  /api/v1/events:
    get:
      tags: [system]
      operationId: events
      summary: Server-sent events
      description: |
        Event names and JSON data:
        `case` `{"id","status","progress"}` on every state change and progress step
        (at most ~5 per second per case);
        `study` `{"id","status","progress","evaluations","best_objective"}`;
        `evaluation` `{"study_id", …Evaluation}` as each study evaluation finishes.
        A keep-alive comment every 15 s.
      responses:
        "403": { $ref: "#/components/responses/Forbidden" }
        "200":
          description: An endless event stream.
          content:
            text/event-stream:
              schema: { type: string }
  /:
    get:
      tags: [system]
      operationId: dashboard
      summary: The browser dashboard
      responses:
        "403": { $ref: "#/components/responses/Forbidden" }
        "200":
          description: The dashboard page.
          content:
            text/html:
              schema: { type: string }
  /assets/{path}:
    get:
      tags: [system]
      operationId: asset
      summary: A static asset of the dashboard
      parameters:
        - name: path
          in: path
          required: true
          schema: { type: string }
      responses:
        "403": { $ref: "#/components/responses/Forbidden" }
        "200":
          description: The asset (JavaScript, CSS, …).
          content:
            "*/*":
              schema: { type: string }
        "404":
          description: No such asset.
          content:
            text/plain:
              schema: { type: string }
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
      description: Needed on every POST when the service is started with a token.
  parameters:
    Id:
      name: id
      in: path
      required: true
      schema: { type: string }
    Status:
      name: status
      in: query
      required: false
      schema: { $ref: "#/components/schemas/Status" }
    Limit:
      name: limit
      in: query
      required: false
      schema: { type: integer, minimum: 1, maximum: 500, default: 50 }
    Offset:
      name: offset
      in: query
      required: false
      schema: { type: integer, minimum: 0, default: 0 }
  responses:
    BadRequest:
      description: A query parameter is wrong.
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    MalformedJson:
      description: The body is not JSON.
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    Unauthorized:
      description: The bearer token is missing or wrong.
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    NotFound:
      description: No such resource (or its output does not exist yet).
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    Conflict:
      description: The job has already finished.
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    PayloadTooLarge:
      description: The body exceeds the configured limit.
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    Invalid:
      description: The document is invalid; one entry per field path.
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    QueueFull:
      description: >-
        The queue is full, or the last hour recorded the service's most new records
        (`max_new_per_hour`, cached cases included); retry later.
      headers:
        Retry-After:
          schema: { type: integer }
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    Forbidden:
      description: >-
        The `Host` is not one this service answers for (DNS rebinding), or a mutating
        request came from a foreign `Origin` (cross-site submission).
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    UnsupportedMediaType:
      description: A request body that is not `application/json`.
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    Busy:
      description: As many previews as the service computes at once are running; retry shortly.
      headers:
        Retry-After:
          schema: { type: integer }
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    Unavailable:
      description: The service is shutting down.
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
  schemas:
    Problem:
      type: object
      description: RFC 9457 problem details.
      required: [type, title, status]
      properties:
        type: { type: string, description: "`about:blank` or `/problems/<kind>`" }
        title: { type: string }
        status: { type: integer }
        detail: { type: string }
        errors:
          type: array
          description: Present for 422 validation failures.
          items: { $ref: "#/components/schemas/FieldError" }
    FieldError:
      type: object
      required: [path, message]
      properties:
        path: { type: string, description: "Dot path of the field; empty for the document itself." }
        message: { type: string }
    Health:
      type: object
      required: [status, queued, running, workers]
      properties:
        status: { const: ok }
        queued: { type: integer, minimum: 0 }
        running: { type: integer, minimum: 0 }
        workers: { type: integer, minimum: 1 }
    Status:
      type: string
      enum: [queued, running, succeeded, failed, cancelled]
    Timestamp:
      type: [string, "null"]
      format: date-time
    CaseAccepted:
      type: object
      required: [id, status, case_hash]
      properties:
        id: { type: string }
        status: { type: string, enum: [queued, succeeded] }
        case_hash: { type: string }
    StudyAccepted:
      type: object
      required: [id, status]
      properties:
        id: { type: string }
        status: { const: queued }
    CaseSummary:
      type: object
      required: [id, name, status, progress, fidelity, case_hash, created_at, started_at, finished_at, error, feasible, metrics]
      properties:
        id: { type: string }
        name: { type: string }
        status: { $ref: "#/components/schemas/Status" }
        progress: { type: number, minimum: 0, maximum: 1 }
        fidelity: { $ref: "#/components/schemas/Fidelity" }
        case_hash: { type: string }
        created_at: { type: string, format: date-time }
        started_at: { $ref: "#/components/schemas/Timestamp" }
        finished_at: { $ref: "#/components/schemas/Timestamp" }
        error: { type: [string, "null"] }
        feasible: { type: [boolean, "null"] }
        metrics:
          oneOf:
            - { $ref: "#/components/schemas/Metrics" }
            - { type: "null" }
    CaseDetail:
      allOf:
        - $ref: "#/components/schemas/CaseSummary"
        - type: object
          required: [case, result]
          properties:
            case: { $ref: "#/components/schemas/Case" }
            result:
              oneOf:
                - { $ref: "#/components/schemas/RunResult" }
                - { type: "null" }
    CaseList:
      type: object
      required: [items, total, limit, offset]
      properties:
        items: { type: array, items: { $ref: "#/components/schemas/CaseSummary" } }
        total: { type: integer, minimum: 0 }
        limit: { type: integer }
        offset: { type: integer }
    StudySummary:
      type: object
      required: [id, name, status, method, objective_metric, progress, evaluations, max_evaluations, created_at, started_at, finished_at, error, best]
      properties:
        id: { type: string }
        name: { type: string }
        status: { $ref: "#/components/schemas/Status" }
        method: { $ref: "#/components/schemas/Method" }
        objective_metric: { type: string, description: "The metric the study optimises (its objective's `metric`)." }
        progress: { type: number, minimum: 0, maximum: 1 }
        evaluations: { type: integer, minimum: 0 }
        max_evaluations: { type: integer, minimum: 1 }
        created_at: { type: string, format: date-time }
        started_at: { $ref: "#/components/schemas/Timestamp" }
        finished_at: { $ref: "#/components/schemas/Timestamp" }
        error: { type: [string, "null"] }
        best:
          oneOf:
            - { $ref: "#/components/schemas/Evaluation" }
            - { type: "null" }
    StudyDetail:
      allOf:
        - $ref: "#/components/schemas/StudySummary"
        - type: object
          required: [study, result]
          properties:
            study: { $ref: "#/components/schemas/Study" }
            result:
              oneOf:
                - { $ref: "#/components/schemas/StudyResult" }
                - { type: "null" }
    StudyList:
      type: object
      required: [items, total, limit, offset]
      properties:
        items: { type: array, items: { $ref: "#/components/schemas/StudySummary" } }
        total: { type: integer, minimum: 0 }
        limit: { type: integer }
        offset: { type: integer }
    EvaluationList:
      type: object
      required: [items]
      properties:
        items: { type: array, items: { $ref: "#/components/schemas/Evaluation" } }
    Fidelity:
      type: string
      enum: [lumped, axisymmetric]
    Method:
      type: string
      enum: [nelder-mead, gradient, sweep]
    # ---- the case document (docs/case-format.md) ----
    Case:
      type: object
      additionalProperties: false
      required: [cylinder, receiver, mechanics, valves, control]
      properties:
        name: { type: string, default: case, description: "Label; not part of the canonical hash." }
        gas:
          type: object
          additionalProperties: false
          properties:
            gamma: { type: number, exclusiveMinimum: 1, default: 1.4, description: "Ratio of specific heats (–)." }
            gas_constant: { type: number, exclusiveMinimum: 0, default: 287.05, description: "J/(kg·K)." }
        environment:
          type: object
          additionalProperties: false
          properties:
            pressure: { type: number, exclusiveMinimum: 0, default: 101325, description: Pa }
            temperature: { type: number, exclusiveMinimum: 0, default: 293.15, description: K }
        cylinder:
          type: object
          additionalProperties: false
          required: [bore, rod_diameter, stroke, dead_volume_drive, dead_volume_cushion]
          properties:
            bore: { type: number, exclusiveMinimum: 0, description: "Bore diameter (m)." }
            rod_diameter: { type: number, minimum: 0, description: "Rod diameter (m), in [0, bore)." }
            stroke: { type: number, exclusiveMinimum: 0, description: "Piston stroke (m)." }
            drive_side: { type: string, enum: [rod, cap], default: rod }
            dead_volume_drive: { type: number, minimum: 0, description: m³ }
            dead_volume_cushion: { type: number, minimum: 0, description: m³ }
            heat_transfer_coefficient: { type: number, minimum: 0, default: 0, description: "W/(m²·K); 0 = adiabatic." }
            wall_temperature: { type: [number, "null"], description: "K; defaults to the environment." }
        initial:
          type: object
          additionalProperties: false
          properties:
            drive_pressure: { type: [number, "null"], description: Pa }
            drive_temperature: { type: [number, "null"], description: K }
            cushion_pressure: { type: [number, "null"], description: Pa }
            cushion_temperature: { type: [number, "null"], description: K }
        receiver:
          type: object
          additionalProperties: false
          required: [volume, pressure]
          properties:
            volume: { type: number, exclusiveMinimum: 0, description: m³ }
            pressure: { type: number, exclusiveMinimum: 0, description: Pa }
            temperature: { type: [number, "null"], description: K }
        mechanics:
          type: object
          additionalProperties: false
          required: [tackle_ratio, piston_mass, cart_mass, uav_mass, guide_length]
          properties:
            tackle_ratio: { type: number, exclusiveMinimum: 0, description: "Cart travel / piston travel (–)." }
            tackle_efficiency: { type: number, exclusiveMinimum: 0, maximum: 1, default: 1 }
            piston_mass: { type: number, exclusiveMinimum: 0, description: kg }
            cart_mass: { type: number, minimum: 0, description: kg }
            uav_mass: { type: number, minimum: 0, description: kg }
            guide_length: { type: number, exclusiveMinimum: 0, description: "Cart travel at release (m), below n·stroke." }
            rail_angle_deg: { type: number, exclusiveMinimum: -90, exclusiveMaximum: 90, default: 0 }
            rail_friction: { type: number, minimum: 0, default: 0 }
            seal_friction: { type: number, minimum: 0, default: 0, description: N }
            friction_velocity: { type: number, exclusiveMinimum: 0, default: 0.01, description: m/s }
            viscous_friction: { type: number, minimum: 0, default: 0, description: N·s/m }
            end_stop:
              type: object
              additionalProperties: false
              properties:
                stiffness: { type: number, minimum: 0, default: 2.0e8, description: N/m }
                damping: { type: number, minimum: 0, default: 2.0e4, description: N·s/m }
        valves:
          type: object
          additionalProperties: false
          required: [supply, rv1, rv2]
          properties:
            supply: { $ref: "#/components/schemas/Valve" }
            rv1: { $ref: "#/components/schemas/Valve" }
            rv2: { $ref: "#/components/schemas/Valve" }
        control:
          type: object
          additionalProperties: false
          required: [braking_length]
          properties:
            braking_length: { type: number, exclusiveMinimum: 0, description: "Reed switch: cart travel before the end (m), in (0, n·stroke)." }
            rv2_reopen: { $ref: "#/components/schemas/Rv2Reopen" }
            lock_release_pressure: { type: [number, "null"], description: Pa }
        limits:
          type: object
          additionalProperties: false
          properties:
            impact_speed: { type: number, exclusiveMinimum: 0, default: 1.1, description: m/s }
            bounce_back: { type: number, minimum: 0, default: 0.005, description: m }
            max_pressure: { type: [number, "null"], description: Pa }
        solver:
          type: object
          additionalProperties: false
          properties:
            fidelity: { $ref: "#/components/schemas/Fidelity" }
            t_end: { type: number, exclusiveMinimum: 0, default: 0.8, description: "s; at most the service's max_t_end." }
            cells_radial: { type: integer, minimum: 1, default: 20, description: "Radial cells across the bore radius; the chamber with the rod keeps the cells outside it (same radial cell size in both chambers)." }
            cell_size: { type: number, exclusiveMinimum: 0, default: 0.01, description: m }
            cfl: { type: number, exclusiveMinimum: 0, maximum: 1, default: 0.8 }
            eddy_viscosity: { type: number, minimum: 0, maximum: 10, description: "m²/s, axisymmetric model: the kinematic eddy viscosity of both chambers. Absent: each chamber's from its largest port as a round jet's (0.0153 a* d); 0: the inviscid (Euler) model." }
            order: { type: integer, enum: [1, 2], default: 2 }
            frames: { type: integer, minimum: 0, default: 200 }
            rtol: { type: number, minimum: 1.0e-12, maximum: 1.0e-2, default: 1.0e-8 }
            series_interval: { type: number, exclusiveMinimum: 0, default: 2.0e-4, description: s }
    Valve:
      type: object
      additionalProperties: false
      description: An orifice (`diameter`, `discharge_coefficient`) or ISO 6358 data (`sonic_conductance`, `critical_ratio`).
      properties:
        diameter: { type: [number, "null"], description: m }
        discharge_coefficient: { type: number, exclusiveMinimum: 0, maximum: 1, default: 0.8 }
        sonic_conductance: { type: [number, "null"], description: "m³/(s·Pa)" }
        critical_ratio: { type: [number, "null"] }
        delay: { type: number, minimum: 0, default: 0, description: s }
        stroke_time: { type: number, minimum: 0, default: 0, description: s }
        port_radius: { type: number, minimum: 0, default: 0, description: "m, within the cover." }
    Rv2Reopen:
      description: When RV2 re-opens after the reed switch.
      oneOf:
        - type: object
          additionalProperties: false
          required: [trigger]
          properties: { trigger: { enum: [stop, never] } }
        - type: object
          additionalProperties: false
          required: [trigger, time]
          properties: { trigger: { const: delay }, time: { type: number, minimum: 0 } }
        - type: object
          additionalProperties: false
          required: [trigger, braking_length]
          properties: { trigger: { const: position }, braking_length: { type: number, exclusiveMinimum: 0 } }
    # ---- the study document ----
    Study:
      type: object
      additionalProperties: true
      required: [case, variables, objective, method]
      properties:
        name: { type: string }
        case: { $ref: "#/components/schemas/Case" }
        variables:
          type: array
          minItems: 1
          items:
            type: object
            additionalProperties: false
            required: [path, lower, upper]
            properties:
              path: { type: string, description: "Dot path of a numeric case field." }
              lower: { type: number }
              upper: { type: number }
              initial: { type: [number, "null"] }
              values:
                type: array
                minItems: 1
                maxItems: 256
                items: { type: number }
                description: >-
                  Catalogue values (a valve maker's diameters), strictly ascending, inside
                  [lower, upper]; at most 4 variables have them. The search runs over the
                  whole range with half of max_evaluations, then the other variables are
                  tuned for each combination of the catalogue values bracketing its best;
                  the study's best takes catalogue values.
        objective:
          type: object
          additionalProperties: false
          required: [metric, sense]
          properties:
            metric: { $ref: "#/components/schemas/MetricName" }
            sense: { type: string, enum: [minimize, maximize] }
        constraints:
          type: [array, "null"]
          items:
            type: object
            additionalProperties: false
            required: [metric]
            properties:
              metric: { $ref: "#/components/schemas/MetricName" }
              max: { type: [number, "null"] }
              min: { type: [number, "null"] }
        method: { $ref: "#/components/schemas/Method" }
        samples: { type: [integer, "null"], minimum: 1 }
        max_evaluations: { type: integer, minimum: 1, default: 300 }
        verify_fidelity:
          oneOf:
            - { $ref: "#/components/schemas/Fidelity" }
            - { type: "null" }
        sweep:
          type: string
          enum: [grid, lhs]
          default: lhs
          description: How a sweep places its samples (full factorial or seeded Latin hypercube).
        seed: { type: integer, minimum: 0, description: Seed of the Latin hypercube samples. }
        nelder_mead:
          type: object
          additionalProperties: false
          description: Options of the Nelder–Mead method.
          properties:
            initial_step: { type: number, description: "Initial simplex edge, fraction of each variable's range." }
            sd_tolerance: { type: number, description: "Stop a round when the simplex's encoded costs spread below this." }
            restarts: { type: integer, minimum: 0 }
            start_samples: { type: integer, minimum: 0, description: "Latin-hypercube designs scored first; 0 = a fifth of the budget with `global`." }
            global: { type: boolean, default: true, description: "Feasibility-first space-filling start and multi-start restarts (the default)." }
        gradient:
          type: object
          additionalProperties: false
          description: Options of the gradient method (finite differences, augmented Lagrangian, projected BFGS).
          properties:
            step: { type: number, description: "Finite-difference step, fraction of each variable's range." }
            difference: { type: string, enum: [central, forward] }
            margin: { type: number }
            penalty: { type: number }
            gradient_tolerance: { type: number }
            max_rounds: { type: integer, minimum: 1 }
            max_iterations: { type: integer, minimum: 1 }
            start_samples: { type: integer, minimum: 0, description: "Latin-hypercube designs scored first; 0 = a fifth of the budget with `global`." }
            global: { type: boolean, default: true, description: "Feasibility-first space-filling start and multi-start restarts (the default)." }
        robustness:
          oneOf:
            - { $ref: "#/components/schemas/Robustness" }
            - { type: "null" }
    Robustness:
      type: object
      additionalProperties: false
      required: [parameters]
      description: >-
        Uncertain case parameters. A design is feasible only if every constraint holds in
        every scenario; its violation is its worst scenario's.
      properties:
        parameters:
          type: array
          minItems: 1
          items:
            type: object
            additionalProperties: false
            required: [path, lower, upper]
            properties:
              path: { type: string, description: "Dot path of a numeric case field (not a design variable)." }
              lower: { type: number }
              upper: { type: number }
        scenarios:
          default: corners
          oneOf:
            - { const: corners, description: "The nominal point and all 2^k corners (k ≤ 8)." }
            - type: object
              additionalProperties: false
              required: [lhs]
              description: The nominal point, the corners while k ≤ 4, and `lhs` Latin-hypercube points.
              properties:
                lhs: { type: integer, minimum: 1, maximum: 256 }
                seed: { type: integer, minimum: 0 }
        objective: { type: string, enum: [nominal, worst], default: nominal }
    RobustnessRequest:
      type: object
      additionalProperties: false
      required: [case, robustness]
      properties:
        case: { $ref: "#/components/schemas/Case" }
        robustness: { $ref: "#/components/schemas/Robustness" }
        constraints:
          type: [array, "null"]
          description: Defaults to the case's `limits`.
          items:
            type: object
            additionalProperties: false
            required: [metric]
            properties:
              metric: { $ref: "#/components/schemas/MetricName" }
              max: { type: [number, "null"] }
              min: { type: [number, "null"] }
    ScenarioRun:
      type: object
      required: [kind, values, case_hash, metrics]
      properties:
        kind: { type: string, enum: [nominal, corner, lhs] }
        values: { type: array, items: { type: number }, description: "The uncertain parameters' values, in order." }
        case_hash: { type: string }
        metrics:
          oneOf:
            - { $ref: "#/components/schemas/Metrics" }
            - { type: "null" }
        error: { type: [string, "null"] }
    Margin:
      type: object
      required: [metric, worst, margin, scenario, values]
      properties:
        metric: { $ref: "#/components/schemas/MetricName" }
        max: { type: [number, "null"] }
        min: { type: [number, "null"] }
        worst: { type: [number, "null"], description: "The metric in the scenario where the constraint binds." }
        margin: { type: number, description: "Normalised worst-case margin, (max − worst)/|max|; ≥ 0 holds in every scenario." }
        scenario: { type: integer, minimum: 0, description: "Index of the binding scenario (0 = nominal)." }
        values: { type: array, items: { type: number } }
    Spread:
      type: object
      description: Per metric, its least and largest value over the scenarios and where.
      additionalProperties:
        type: object
        required: [min, max, argmin, argmax]
        properties:
          min: { type: number }
          max: { type: number }
          argmin: { type: integer, minimum: 0 }
          argmax: { type: integer, minimum: 0 }
    RobustCheck:
      type: object
      required: [feasible, violation, parameters, scenarios, margins, spread]
      properties:
        feasible: { type: boolean }
        violation: { type: [number, "null"], description: "Σ worst-case violations; null (∞) when a scenario failed." }
        parameters: { type: array, items: { type: string } }
        scenarios: { type: array, items: { $ref: "#/components/schemas/ScenarioRun" } }
        margins: { type: array, items: { $ref: "#/components/schemas/Margin" } }
        spread: { $ref: "#/components/schemas/Spread" }
        error: { type: [string, "null"] }
    MetricName:
      type: string
      enum: [uav_exit_speed, release_time, switch_time, peak_rod_speed, impact_speed, bounce_back,
             peak_overload_launch_g, peak_overload_after_release_g, min_overload_g,
             peak_cushion_pressure, min_drive_pressure_after_switch, final_position, air_used,
             mass_balance_error, energy_balance_error]
    # ---- results ----
    Metrics:
      type: object
      description: The metrics of docs/model.md (SI; null when not reached).
      properties:
        uav_exit_speed: { type: [number, "null"], description: m/s }
        release_time: { type: [number, "null"], description: s }
        switch_time: { type: [number, "null"], description: s }
        peak_rod_speed: { type: [number, "null"], description: m/s }
        impact_speed: { type: [number, "null"], description: m/s }
        bounce_back: { type: [number, "null"], description: m }
        peak_overload_launch_g: { type: [number, "null"], description: g }
        peak_overload_after_release_g: { type: [number, "null"], description: g }
        min_overload_g: { type: [number, "null"], description: g }
        peak_cushion_pressure: { type: [number, "null"], description: Pa }
        min_drive_pressure_after_switch: { type: [number, "null"], description: Pa }
        final_position: { type: [number, "null"], description: m }
        air_used: { type: [number, "null"], description: kg }
        mass_balance_error: { type: [number, "null"] }
        energy_balance_error: { type: [number, "null"] }
    Verdict:
      type: object
      required: [value, limit, ok]
      properties:
        value: { type: [number, "null"] }
        limit: { type: [number, "null"] }
        ok: { type: boolean }
    RunResult:
      type: object
      required: [case_hash, fidelity, metrics, constraints, feasible, events, stats]
      properties:
        case_hash: { type: string }
        fidelity: { $ref: "#/components/schemas/Fidelity" }
        metrics: { $ref: "#/components/schemas/Metrics" }
        constraints: { $ref: "#/components/schemas/Constraints" }
        feasible: { type: boolean }
        events:
          type: array
          items: { $ref: "#/components/schemas/Event" }
        stats:
          type: object
          required: [steps, cell_updates, wall_time_s]
          properties:
            steps: { type: integer }
            cell_updates: { type: integer }
            wall_time_s: { type: number }
            rhs_evaluations: { type: integer }
            eddy_viscosity:
              type: object
              description: "m²/s, axisymmetric runs only: the eddy viscosity each chamber ran with (solver.eddy_viscosity, or a round jet's from its largest port)."
              required: [drive, cushion]
              properties:
                drive: { type: number }
                cushion: { type: number }
    Constraints:
      type: object
      required: [impact_speed, bounce_back]
      properties:
        impact_speed: { $ref: "#/components/schemas/Verdict" }
        bounce_back: { $ref: "#/components/schemas/Verdict" }
        max_pressure: { $ref: "#/components/schemas/Verdict" }
    Event:
      type: object
      required: [t, kind]
      properties:
        t: { type: number, description: s }
        kind: { type: string, description: "unlock, release, switch, valve, stop, reopen, contact, …" }
        detail: { type: string }
        x: { type: [number, "null"], description: m }
        v: { type: [number, "null"], description: m/s }
    # ---- the preview (live bench) ----
    PreviewRequest:
      type: object
      additionalProperties: false
      required: [case]
      properties:
        case: { $ref: "#/components/schemas/Case" }
        rows: { type: integer, minimum: 2, maximum: 1000, default: 1000, description: "Most rows of each series." }
        scenario_rows: { type: integer, minimum: 2, maximum: 1000, description: "Most rows of each scenario's series (default `rows`)." }
        robustness:
          description: "Tolerances: every scenario is run too (at most 33 scenarios)."
          oneOf:
            - { $ref: "#/components/schemas/Robustness" }
            - { type: "null" }
    PreviewRun:
      type: object
      required: [metrics, constraints, feasible, events, series, steps, wall_time_s, series_interval]
      properties:
        metrics: { $ref: "#/components/schemas/Metrics" }
        constraints: { $ref: "#/components/schemas/Constraints" }
        feasible: { type: boolean }
        events:
          type: array
          items: { $ref: "#/components/schemas/Event" }
        series: { $ref: "#/components/schemas/Series" }
        steps: { type: integer, minimum: 0, description: Accepted time steps. }
        wall_time_s: { type: number, minimum: 0, description: Wall time of the solve (s). }
        series_interval: { type: number, exclusiveMinimum: 0, description: "Sampling interval of the series (s): the case's, or coarser so that about `rows` samples cover t_end (samples come from the dense output: no metric changes)." }
    Preview:
      description: >-
        The nominal run (the case as sent) and its canonical hash; with a robustness
        block, every scenario's run and the worst case over them.
      allOf:
        - { $ref: "#/components/schemas/PreviewRun" }
        - type: object
          required: [case_hash, robust]
          properties:
            case_hash: { type: string }
            robust:
              oneOf:
                - { $ref: "#/components/schemas/RobustPreview" }
                - { type: "null" }
    RobustPreview:
      type: object
      required: [feasible, constraints, worst_scenario, scenarios]
      properties:
        feasible: { type: boolean, description: Every scenario is feasible. }
        constraints:
          allOf: [{ $ref: "#/components/schemas/Constraints" }]
          description: Each constraint at its largest value over the scenarios; ok when it holds in every one.
        worst_scenario: { type: integer, minimum: 0, description: "Index of the scenario furthest past (or nearest to) a limit." }
        scenarios:
          type: array
          description: Nominal first.
          items:
            allOf:
              - { $ref: "#/components/schemas/PreviewRun" }
              - type: object
                required: [kind, values]
                properties:
                  kind: { type: string, enum: [nominal, corner, lhs] }
                  values: { type: array, items: { type: number }, description: "The parameters' values, in the block's order." }
    Series:
      type: object
      description: Column arrays of equal length, keyed by column name (SI).
      required: [t, x, v, a_cart_g, p_drive, p_cushion, p_receiver, f_supply, f_rv1, f_rv2, T_drive, T_cushion]
      additionalProperties: { $ref: "#/components/schemas/Column" }
      properties:
        t: { $ref: "#/components/schemas/Column" }
        x: { $ref: "#/components/schemas/Column" }
        v: { $ref: "#/components/schemas/Column" }
        a_cart_g: { $ref: "#/components/schemas/Column" }
        p_drive: { $ref: "#/components/schemas/Column" }
        p_cushion: { $ref: "#/components/schemas/Column" }
        p_receiver: { $ref: "#/components/schemas/Column" }
        f_supply: { $ref: "#/components/schemas/Column" }
        f_rv1: { $ref: "#/components/schemas/Column" }
        f_rv2: { $ref: "#/components/schemas/Column" }
        T_drive: { $ref: "#/components/schemas/Column" }
        T_cushion: { $ref: "#/components/schemas/Column" }
    Column:
      type: array
      items: { type: [number, "null"] }
    ChamberField:
      type: object
      description: >-
        One chamber on its (r, z) grid; cells z-major (index = iz·nr + ir). The cell
        values (p, rho, T, u_r, u_z) are given in single precision (7 significant
        digits); the faces in double precision.
      required: [chamber, r_faces, z_faces, p, rho, T, u_r, u_z]
      properties:
        chamber: { type: string, enum: [drive, cushion] }
        r_faces: { $ref: "#/components/schemas/Column" }
        z_faces: { $ref: "#/components/schemas/Column" }
        p: { $ref: "#/components/schemas/Column" }
        rho: { $ref: "#/components/schemas/Column" }
        T: { $ref: "#/components/schemas/Column" }
        u_r: { $ref: "#/components/schemas/Column" }
        u_z: { $ref: "#/components/schemas/Column" }
    FieldFrames:
      type: object
      required: [bore_radius, rod_radius, stroke, drive_side, frames]
      properties:
        bore_radius: { type: number }
        rod_radius: { type: number }
        stroke: { type: number }
        drive_side: { type: string, enum: [rod, cap] }
        frames:
          type: array
          items:
            type: object
            required: [t, piston_position, drive, cushion]
            properties:
              t: { type: number }
              piston_position: { type: number }
              drive: { $ref: "#/components/schemas/ChamberField" }
              cushion: { $ref: "#/components/schemas/ChamberField" }
    Evaluation:
      type: object
      required: [index, variables, case_hash, metrics, objective, feasible, violation, error]
      properties:
        index: { type: integer, minimum: 0 }
        variables: { type: array, items: { type: number } }
        case_hash: { type: string }
        metrics:
          oneOf:
            - { $ref: "#/components/schemas/Metrics" }
            - { type: "null" }
        objective: { type: [number, "null"] }
        feasible: { type: boolean }
        violation: { type: [number, "null"], description: "Σ constraint violations; null (∞) for a failed run." }
        error: { type: [string, "null"] }
        scenarios:
          type: array
          items: { $ref: "#/components/schemas/ScenarioRun" }
          description: A robust study's scenario runs of the design, nominal first.
        spread: { $ref: "#/components/schemas/Spread" }
    StudyResult:
      type: object
      required: [evaluations, best, closest, message]
      properties:
        evaluations: { type: array, items: { $ref: "#/components/schemas/Evaluation" } }
        best:
          oneOf:
            - type: object
              required: [evaluation, case, verification]
              properties:
                evaluation: { $ref: "#/components/schemas/Evaluation" }
                case: { $ref: "#/components/schemas/Case" }
                verification:
                  oneOf:
                    - { $ref: "#/components/schemas/RunResult" }
                    - { type: "null" }
                verification_error: { type: [string, "null"] }
                worst_case:
                  type: array
                  items: { $ref: "#/components/schemas/Margin" }
                  description: A robust study's worst case of each constraint.
            - { type: "null" }
        closest:
          oneOf:
            - { $ref: "#/components/schemas/Evaluation" }
            - { type: "null" }
        message: { type: string }
        off_catalogue:
          oneOf:
            - { $ref: "#/components/schemas/Evaluation" }
            - { type: "null" }
          description: >-
            With catalogue variables: the search's own best design, off the catalogue
            values (the best design's values bracket it).
        solver_runs: { type: integer, minimum: 0, description: "Cases solved for this run of the study (result-cache misses)." }
