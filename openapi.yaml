openapi: 3.1.0
info:
  title: meshmend service
  version: 0.1.0
  summary: Fill holes in 3D scan meshes, asynchronously.
  description: |
    Upload a mesh (PLY, OBJ, STL or OFF) with optional fill parameters; the service queues a
    job, fills the holes with the same pipeline as `meshmend fill`, and keeps the result for
    download in any of the four formats.

    **Validation.** Uploads up to `MESHMEND_INLINE_VALIDATION_BYTES` (64 MiB by default) are
    read and validated while the request is open, so a bad mesh is a 4xx answer to the
    `POST`. Larger uploads are only checked for a known format at submission (so the
    server's memory does not grow with the upload); they are read by the worker, and a bad
    mesh then makes the job `failed` with the same problem object in `error` (no retry).
    `input.validated` tells which case applies.

    **Errors** are RFC 9457 `application/problem+json` objects. `type` is stable per kind
    (`https://meshmend.dev/problems/{code}`); `code` repeats its last segment.

    **Jobs** move `queued → running → succeeded | failed | canceled`. A running job whose
    process dies is queued again once its lease expires and counts an attempt; after
    `max_attempts` it fails with `attempts-exhausted`. Execution is at least once; the result
    of the attempt that finishes is the one kept.

    **API keys.** When the server has keys configured (`MESHMEND_API_KEYS`), every `/v1`
    request needs `Authorization: Bearer TOKEN`; a missing or unknown key is `401`
    (`unauthorized`). A job belongs to the key that created it: another key gets `404` for
    it, exactly as for a job that does not exist, and does not see it in the list; an admin
    key sees every job. With no keys configured (the default, loopback only) no header is
    needed and every caller sees every job. `/healthz`, `/readyz`, `/metrics` and this
    document never need a key.

    **Replicas.** With PostgreSQL and an S3-compatible store, any replica answers any
    request; a job is claimed by one worker at a time and its result is readable from all.
  license:
    name: MIT OR Apache-2.0
servers:
  - url: http://127.0.0.1:8080
    description: Default `meshmend serve` address
tags:
  - name: jobs
  - name: operations
security:
  - apiKey: []
  - {}
paths:
  /v1/jobs:
    post:
      tags: [jobs]
      operationId: submitJob
      summary: Submit a mesh to fill
      description: |
        `multipart/form-data` with a `mesh` file part and an optional `params` part (JSON,
        see `FillParams`). Send `params` first: it is validated before the mesh is stored. The
        mesh is streamed to disk, never held in memory whole.

        With an `Idempotency-Key`, a retry of the same request (same key, same params, same
        mesh bytes, same API key) does not create a second job: it answers `202` with the
        first job and `Idempotent-Replayed: true`, whichever replica it reaches and whatever
        state the job is in, and across deploys that change a default. Params are compared as
        sent (the JSON's key order, whitespace and number spelling aside, not its resolved
        defaults: an explicit default is other params). The same key with other params or another mesh is
        `422` (`idempotency-key-reused`). Keys are kept with the job (per API key).
      parameters:
        - name: Idempotency-Key
          in: header
          required: false
          description: 'A client-chosen unique key for this upload (draft-ietf-httpapi-idempotency-key-header), e.g. `"8e03978e-40d5-43e8-bc93-6894a57f9324"`; 1 to 255 visible ASCII characters.'
          schema:
            type: string
            minLength: 1
            maxLength: 255
            pattern: '^[!-~]+$'
      requestBody:
        required: true
        content:
          multipart/form-data:
            schema:
              type: object
              required: [mesh]
              additionalProperties: false
              properties:
                params:
                  $ref: '#/components/schemas/FillParams'
                mesh:
                  type: string
                  contentMediaType: application/octet-stream
                  description: The mesh file (PLY, OBJ, STL or OFF; the format is read from its content).
            encoding:
              params:
                contentType: application/json
              mesh:
                contentType: application/octet-stream
            examples:
              squareHole:
                summary: A 3×3 grid with its middle square missing (OFF)
                value:
                  params:
                    mode: smooth
                  mesh: "OFF\n16 16 0\n0 0 0\n1 0 0\n2 0 0\n3 0 0\n0 1 0\n1 1 0\n2 1 0\n3 1 0\n0 2 0\n1 2 0\n2 2 0\n3 2 0\n0 3 0\n1 3 0\n2 3 0\n3 3 0\n3 0 1 5\n3 0 5 4\n3 1 2 6\n3 1 6 5\n3 2 3 7\n3 2 7 6\n3 4 5 9\n3 4 9 8\n3 6 7 11\n3 6 11 10\n3 8 9 13\n3 8 13 12\n3 9 10 14\n3 9 14 13\n3 10 11 15\n3 10 15 14\n"
      responses:
        '202':
          description: Accepted; poll the job at `Location`.
          headers:
            Location:
              required: true
              description: The job, `/v1/jobs/{id}`.
              schema:
                type: string
            Retry-After:
              description: Seconds before the first poll is worth it.
              schema:
                type: integer
            Idempotent-Replayed:
              description: '`true` when this answers a retried `Idempotency-Key`: the job is the first request''s.'
              schema:
                type: string
                enum: ['true']
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Job'
              examples:
                queued:
                  $ref: '#/components/examples/QueuedJob'
          links:
            GetJob:
              operationId: getJob
              parameters:
                id: $response.body#/id
            GetResult:
              operationId: getResult
              parameters:
                id: $response.body#/id
            DeleteJob:
              operationId: deleteJob
              parameters:
                id: $response.body#/id
        '400':
          $ref: '#/components/responses/BadRequest'
        '401':
          $ref: '#/components/responses/Unauthorized'
        '413':
          description: The upload is larger than `MESHMEND_MAX_UPLOAD_BYTES` or the API key's `upload=` limit (`upload-too-large`).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: The `mesh` part is empty or not a PLY, OBJ, STL or OFF file (`unsupported-format`).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
              examples:
                notAMesh:
                  value:
                    type: https://meshmend.dev/problems/unsupported-format
                    title: Not a supported mesh file
                    status: 415
                    code: unsupported-format
                    detail: the `mesh` part is not a PLY, OBJ, STL or OFF file (its first bytes match none of them)
        '422':
          description: |
            Invalid parameters (`invalid-params`, with `field`), an unreadable or invalid mesh
            (`invalid-mesh`: truncated, lying header counts, non-manifold, non-finite
            coordinates, ...), a mesh over `MESHMEND_MAX_VERTICES` (`mesh-too-large`), or an
            `Idempotency-Key` already used for a different request (`idempotency-key-reused`).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
              examples:
                badParams:
                  value:
                    type: https://meshmend.dev/problems/invalid-params
                    title: Invalid fill parameters
                    status: 422
                    code: invalid-params
                    field: smoothing.lambda
                    detail: 'invalid parameter `smoothing.lambda`: must be in (0, 1], got 5'
                truncated:
                  value:
                    type: https://meshmend.dev/problems/invalid-mesh
                    title: Invalid mesh
                    status: 422
                    code: invalid-mesh
                    detail: 'PLY: the input ends at line 40 while reading vertex 31 of 81 declared'
                keyReused:
                  value:
                    type: https://meshmend.dev/problems/idempotency-key-reused
                    title: Idempotency key reused
                    status: 422
                    code: idempotency-key-reused
                    detail: the Idempotency-Key was already used for job 0193c1a2-7b1e-7c3a-9d2f-4e5a6b7c8d9e with different params or a different mesh
        '429':
          description: The API key already has its limit of jobs queued or running (`too-many-jobs`, its `active=` limit). Retry after `Retry-After` seconds.
          headers:
            Retry-After:
              required: true
              schema:
                type: integer
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          $ref: '#/components/responses/Unavailable'
    get:
      tags: [jobs]
      operationId: listJobs
      summary: List jobs, newest first
      description: The jobs of the calling API key (all jobs for an admin key, or when no keys are configured).
      parameters:
        - name: state
          in: query
          required: false
          schema:
            $ref: '#/components/schemas/State'
        - name: cursor
          in: query
          required: false
          description: '`next_cursor` of the previous page (opaque).'
          schema:
            type: string
            format: uuid
        - name: limit
          in: query
          required: false
          schema:
            type: integer
            minimum: 1
            maximum: 100
            default: 20
      responses:
        '200':
          description: One page of jobs.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobList'
        '400':
          $ref: '#/components/responses/BadRequest'
        '401':
          $ref: '#/components/responses/Unauthorized'
  /v1/jobs/{id}:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      tags: [jobs]
      operationId: getJob
      summary: A job's state, progress, input summary, report and error
      responses:
        '200':
          description: The job. While it is queued or running, `Retry-After` suggests the next poll.
          headers:
            Retry-After:
              schema:
                type: integer
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Job'
              examples:
                succeeded:
                  $ref: '#/components/examples/SucceededJob'
        '401':
          $ref: '#/components/responses/Unauthorized'
        '404':
          $ref: '#/components/responses/NotFound'
    delete:
      tags: [jobs]
      operationId: deleteJob
      summary: Cancel a job and delete its files
      description: |
        A queued job is canceled at once (`200`). A running job is asked to stop (`202`,
        `cancel_requested: true`); it becomes `canceled` at the pipeline's next check. Either
        way its files are deleted. For a finished job the files (upload, result) are deleted
        (`200`, `files_deleted: true`; the result then answers `410`). The job record stays,
        so its final state can still be read.
      responses:
        '200':
          description: Canceled, or the finished job's files deleted.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Job'
        '202':
          description: The running job was asked to stop.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Job'
        '401':
          $ref: '#/components/responses/Unauthorized'
        '404':
          $ref: '#/components/responses/NotFound'
  /v1/jobs/{id}/result:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      tags: [jobs]
      operationId: getResult
      summary: Download the filled mesh
      description: |
        Streams the result in the format the job wrote (the input's, or `params.output.format`)
        or in another with `format`. Conversions are made once and kept. `ETag` is strong;
        `If-None-Match` answers `304`.
      parameters:
        - name: format
          in: query
          required: false
          schema:
            type: string
            enum: [ply, obj, stl, off]
        - name: If-None-Match
          in: header
          required: false
          schema:
            type: string
      responses:
        '200':
          description: The mesh file.
          headers:
            ETag:
              required: true
              schema:
                type: string
            Content-Disposition:
              required: true
              description: '`attachment; filename="{input name}-filled.{ext}"`'
              schema:
                type: string
          content:
            application/octet-stream:
              schema:
                type: string
                contentMediaType: application/octet-stream
            model/stl:
              schema:
                type: string
                contentMediaType: model/stl
            model/obj:
              schema:
                type: string
                contentMediaType: model/obj
        '304':
          description: Not modified (`If-None-Match` matched).
        '400':
          $ref: '#/components/responses/BadRequest'
        '401':
          $ref: '#/components/responses/Unauthorized'
        '404':
          $ref: '#/components/responses/NotFound'
        '409':
          description: 'The job has no result (`no-result`): it is queued, running, failed or canceled.'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '410':
          description: The result expired (`MESHMEND_RESULT_TTL_SECONDS`) or was deleted (`result-gone`).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /healthz:
    get:
      tags: [operations]
      operationId: healthz
      security: []
      summary: Liveness (the process answers; no dependency is checked)
      responses:
        '200':
          description: Alive.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Status'
  /readyz:
    get:
      tags: [operations]
      operationId: readyz
      security: []
      summary: Readiness (job store answers, blob storage writable, not shutting down)
      responses:
        '200':
          description: Ready.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Status'
        '503':
          $ref: '#/components/responses/Unavailable'
  /metrics:
    get:
      tags: [operations]
      operationId: metrics
      security: []
      summary: Prometheus metrics
      description: |
        `meshmend_jobs{state}`, `meshmend_queue_depth`, `meshmend_worker_busy`,
        `meshmend_workers`, `meshmend_uploads_total{outcome}`, `meshmend_upload_bytes_total`,
        `meshmend_upload_duration_seconds`, `meshmend_job_attempts_total{outcome}`,
        `meshmend_job_duration_seconds`, `meshmend_stage_duration_seconds{stage}`,
        `meshmend_http_requests_total{method,route,status}`.
      responses:
        '200':
          description: Prometheus text exposition format 0.0.4.
          content:
            text/plain:
              schema:
                type: string
  /openapi.yaml:
    get:
      tags: [operations]
      operationId: openapi
      security: []
      summary: This document
      responses:
        '200':
          description: The OpenAPI document.
          content:
            application/yaml: {}
components:
  parameters:
    JobId:
      name: id
      in: path
      required: true
      description: Job id (a UUIDv7).
      schema:
        type: string
        format: uuid
  securitySchemes:
    apiKey:
      type: http
      scheme: bearer
      description: |
        An API key configured on the server (`MESHMEND_API_KEYS=name:TOKEN,…` or
        `MESHMEND_API_KEYS_FILE`), sent as `Authorization: Bearer TOKEN`. Required on `/v1`
        when the server has keys; not used when it has none.
  responses:
    Unauthorized:
      description: No API key, a malformed `Authorization` header, or an unknown key (`unauthorized`).
      headers:
        WWW-Authenticate:
          required: true
          schema:
            type: string
            example: Bearer realm="meshmend"
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
    BadRequest:
      description: 'A malformed request (`bad-request`): not multipart, missing `mesh` part, unknown part, bad query value.'
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
    NotFound:
      description: No such job, or a job of another API key (`not-found`; the answer is the same, so a job's existence is not revealed).
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
    Unavailable:
      description: |
        The queue is full (`queue-full`, `MESHMEND_MAX_QUEUE_DEPTH`), the server is shutting down
        (`shutting-down`) or a dependency does not answer (`not-ready`). Retry after
        `Retry-After` seconds.
      headers:
        Retry-After:
          required: true
          schema:
            type: integer
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
  schemas:
    State:
      type: string
      enum: [queued, running, succeeded, failed, canceled]
    Status:
      type: object
      required: [status]
      properties:
        status:
          type: string
          enum: [ok, ready]
    Problem:
      type: object
      description: RFC 9457 problem details.
      required: [type, title, status, detail, code]
      properties:
        type:
          type: string
          format: uri
        title:
          type: string
        status:
          type: integer
          minimum: 400
          maximum: 599
        detail:
          type: string
        code:
          type: string
          enum:
            - bad-request
            - invalid-params
            - unsupported-format
            - invalid-mesh
            - mesh-too-large
            - upload-too-large
            - queue-full
            - shutting-down
            - not-ready
            - not-found
            - unauthorized
            - too-many-jobs
            - idempotency-key-reused
            - method-not-allowed
            - no-result
            - result-gone
            - fill-failed
            - attempts-exhausted
            - internal
        instance:
          type: string
        field:
          type: string
          description: The rejected parameter (`invalid-params`).
        retry_after:
          type: integer
          minimum: 0
    JobList:
      type: object
      required: [jobs, next_cursor]
      properties:
        jobs:
          type: array
          items:
            $ref: '#/components/schemas/Job'
        next_cursor:
          type: [string, 'null']
          description: Pass as `cursor` for the next page; `null` on the last page.
    Job:
      type: object
      required:
        - id
        - state
        - stage
        - progress
        - attempt
        - max_attempts
        - cancel_requested
        - created_at
        - updated_at
        - started_at
        - finished_at
        - expires_at
        - files_deleted
        - timings
        - params
        - input
        - report
        - result
        - error
        - links
      properties:
        id:
          type: string
          format: uuid
        state:
          $ref: '#/components/schemas/State'
        stage:
          type: [string, 'null']
          description: Pipeline stage while running - `load`, `select`, then per hole `triangulate`, `refine`, `fair` and in relief mode `offset`, `smooth`, `laplacian`, `parameterize`, `synthesize`, `highpass`, `reconstruct`, `heights`, `relax`, `seam`, then `coarse_fill` as each hole is done, `assemble`, `write`.
        progress:
          type: number
          minimum: 0
          maximum: 1
          description: Approximate fraction done.
        attempt:
          type: integer
          minimum: 0
        max_attempts:
          type: integer
          minimum: 1
        cancel_requested:
          type: boolean
        owner:
          type: string
          description: Name of the API key that created the job (`anonymous` when the server has no keys).
        created_at:
          type: string
          format: date-time
        updated_at:
          type: string
          format: date-time
        started_at:
          type: [string, 'null']
          format: date-time
        finished_at:
          type: [string, 'null']
          format: date-time
        expires_at:
          type: [string, 'null']
          format: date-time
          description: When a finished job's files are deleted.
        files_deleted:
          type: boolean
        timings:
          type: object
          required: [queued_seconds, run_seconds, stages]
          properties:
            queued_seconds:
              type: [number, 'null']
            run_seconds:
              type: [number, 'null']
            stages:
              type: [object, 'null']
              description: Wall time per stage of the finished attempt, seconds.
              additionalProperties:
                type: number
        params:
          $ref: '#/components/schemas/FillParams'
        input:
          $ref: '#/components/schemas/InputSummary'
        report:
          anyOf:
            - $ref: '#/components/schemas/FillReport'
            - type: 'null'
        result:
          anyOf:
            - $ref: '#/components/schemas/Result'
            - type: 'null'
        error:
          anyOf:
            - $ref: '#/components/schemas/Problem'
            - type: 'null'
        links:
          type: object
          required: [self]
          properties:
            self:
              type: string
    InputSummary:
      type: object
      required: [name, format, bytes, validated]
      description: The upload; counts and loops once it has been read (`validated`).
      properties:
        name:
          type: [string, 'null']
        format:
          type: string
          enum: [ply, obj, stl, off]
        bytes:
          type: integer
          minimum: 0
        validated:
          type: boolean
        vertices:
          type: integer
        faces:
          type: integer
        area:
          type: number
        holes:
          type: integer
          description: Boundary loops that are holes (not outer boundaries).
        loops:
          type: array
          items:
            $ref: '#/components/schemas/BoundaryLoop'
        warnings:
          type: array
          items:
            type: string
    BoundaryLoop:
      type: object
      required: [boundary_edges, perimeter, area, centroid, outer]
      properties:
        boundary_edges:
          type: integer
        perimeter:
          type: number
        area:
          type: number
        centroid:
          type: array
          items:
            type: number
          minItems: 3
          maxItems: 3
        outer:
          type: boolean
          description: The outer boundary of an open scan (never filled by `auto`).
    FillReport:
      type: object
      required: [mode, loops, holes, warnings, seconds]
      properties:
        failed:
          type: array
          description: Selected holes that could not be filled and were left open, with the reason.
          items:
            type: object
            required: [loop_index, reason]
            properties:
              loop_index:
                type: integer
              reason:
                type: string
        stage_times:
          type: array
          description: Whole-call stages (select, holes, assemble), seconds.
          items:
            type: object
            required: [stage, seconds]
            properties:
              stage:
                type: string
              seconds:
                type: number
        mode:
          type: string
          enum: [relief, smooth]
        loops:
          type: array
          items:
            $ref: '#/components/schemas/BoundaryLoop'
        holes:
          type: array
          items:
            $ref: '#/components/schemas/HoleReport'
        warnings:
          type: array
          description: What needs a look (the input's repairs, an outer boundary selected explicitly, a piece of surface inside a hole).
          items:
            type: string
        notes:
          type: array
          description: What needs no action (outer boundaries left open, as `auto` intends).
          items:
            type: string
        seconds:
          type: number
    RimReport:
      type: object
      required: [surroundings_deg, rim_deg, sharpened, faired_edges]
      properties:
        surroundings_deg:
          type: number
          description: 95th percentile of the dihedral angles (degrees, 0 = flat) of the original surface's edges within three rings of the hole.
        rim_deg:
          type: number
          description: The same percentile over the hole's rim edges (one face original, one new), as output.
        sharpened:
          type: number
          minimum: 0
          maximum: 1
          description: Share of the first fill ring's withheld copied heights added back because the rim was smoother than its surroundings (0 when not needed or with seam_repair off).
        faired_edges:
          type: integer
          minimum: 0
          description: Rim edges sharper than the surroundings' percentile that were faired.
    HoleReport:
      type: object
      required: [loop_index, boundary_edges, vertices_added, faces_added]
      properties:
        loop_index:
          type: integer
        boundary_edges:
          type: integer
        area:
          type: number
        offset_radius:
          type: [number, 'null']
          description: Geodesic radius of the exemplar ring used (relief mode).
        exemplar_area_ratio:
          type: [number, 'null']
          description: Exemplar ring area over the hole's (relief mode).
        exemplars:
          type: [integer, 'null']
          description: Exemplar vertices with a complete signature window (relief mode).
        sample_spacing:
          type: [number, 'null']
          description: Signature sample spacing used, in mean edge lengths (relief mode) - `signature.spacing` when given, else 1 or more where the surroundings' relief has a period longer than one window.
        coarse_smoothing:
          type: [string, 'null']
          enum: [implicit, explicit, null]
          description: How the coarse surface S was smoothed (relief mode) - `smoothing.method`, with `auto` resolved.
        relief:
          type: boolean
          description: Whether the hole received synthesized relief (false in smooth mode, or when relief was impossible for this hole; its warnings say why).
        rim:
          description: Relief mode - how the finished hole rim compares with the original surface around it (null otherwise). A visible seam shows as a rim angle far from the surroundings'.
          oneOf:
            - type: 'null'
            - $ref: '#/components/schemas/RimReport'
        vertices_added:
          type: integer
        faces_added:
          type: integer
        stage_times:
          type: array
          items:
            type: object
            required: [stage, seconds]
            properties:
              stage:
                type: string
              seconds:
                type: number
        warnings:
          type: array
          description: What needs a look - this hole's fill is worse for it, or may be (a smaller signature window, a fold at the rim, relief not synthesized and why).
          items:
            type: string
        notes:
          type: array
          description: What the fill did on its own that needs no action (a long loop split by chords, surface edges across the loop avoided).
          items:
            type: string
    Result:
      type: object
      required: [href, format, bytes, formats]
      properties:
        href:
          type: string
        format:
          type: string
          enum: [ply, obj, stl, off]
        bytes:
          type: [integer, 'null']
        formats:
          type: array
          items:
            type: string
            enum: [ply, obj, stl, off]
    FillParams:
      type: object
      description: Fill parameters (DESIGN §3); every field optional, unknown fields rejected.
      additionalProperties: false
      properties:
        mode:
          type: string
          enum: [relief, smooth]
          default: relief
        holes:
          description: '`"auto"` (every loop not classified outer), or one selector object.'
          default: auto
          oneOf:
            - type: string
              const: auto
            - type: object
              additionalProperties: false
              required: [near]
              properties:
                near:
                  type: array
                  minItems: 1
                  items:
                    type: array
                    minItems: 3
                    maxItems: 3
                    items:
                      type: number
            - type: object
              additionalProperties: false
              required: [loops]
              properties:
                loops:
                  type: array
                  minItems: 1
                  items:
                    type: integer
                    minimum: 0
            - type: object
              additionalProperties: false
              required: [max_boundary_edges]
              properties:
                max_boundary_edges:
                  type: integer
                  minimum: 0
        offset_radius:
          type: [number, 'null']
          exclusiveMinimum: 0
          description: Geodesic radius of the exemplar ring; `null` picks it per hole.
        smoothing:
          type: object
          additionalProperties: false
          properties:
            method:
              type: string
              enum: [auto, implicit, explicit]
              default: auto
              description: '`implicit`: one step tied to the signature window; `explicit`: the thesis'' curvature flow (`iterations` × `lambda`); `auto`: implicit where the surroundings'' relief has a pattern scale, explicit where it is broadband (a scan''s: a window-scale low-pass would remove its shape too); implicit when `signature.spacing` is set to other than 1. The hole report''s `coarse_smoothing` says which was used.'
            iterations:
              type: integer
              minimum: 0
              maximum: 1000
              default: 15
            lambda:
              type: number
              exclusiveMinimum: 0
              maximum: 1
              default: 0.5
            relax_iterations:
              type: integer
              minimum: 0
              maximum: 100
              default: 5
        signature:
          type: object
          additionalProperties: false
          properties:
            size:
              type: integer
              enum: [3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31]
              default: 13
            k:
              type: integer
              minimum: 1
              maximum: 16
              default: 3
            metric:
              type: string
              enum: [normal, curvature, mixed]
              default: mixed
            weight:
              type: number
              minimum: 0
              maximum: 1
              default: 0.5
            histogram:
              type: number
              description: Strength of the histogram term (0 = off), which steers the hole's relief values toward the exemplars' distribution.
              minimum: 0
              maximum: 10
              default: 0.75
            spacing:
              type: [number, 'null']
              description: Distance between a signature window's samples, in mean edge lengths of the surroundings. `null` (default) - 1, or more where the surroundings' relief has a clear period longer than one window. Whatever is tied to the window follows (the implicit smoothing, the minimum radius of an automatic exemplar ring, the high-pass and drift cut-offs, the ramps); the hole report's `sample_spacing` says what was used.
              minimum: 0.25
              maximum: 8
              default: null
        search:
          type: string
          enum: [fast, exact]
          default: fast
        order:
          type: string
          description: Synthesis visiting order. `spiral` (rings from the boundary inward, as in the thesis) or `context` (most known context first).
          enum: [spiral, context]
          default: spiral
        output:
          type: object
          additionalProperties: false
          properties:
            format:
              type: [string, 'null']
              enum: [ply, obj, stl, off, null]
              description: Result format; `null` keeps the input's.
            binary:
              type: boolean
              default: true
        copy_heights:
          type: boolean
          default: true
          description: Relief mode - after the reconstruction, give each hole vertex the height of the surface vertex it was synthesized from (centred on the fill's mean, ramped in over one window from the boundary).
        height_match:
          type: boolean
          default: true
          description: Relief mode - after the reconstruction, quantile-match the fill's relief heights to the surroundings' (centred on the fill's mean, ramped in over one window from the boundary).
        seam_repair:
          type: boolean
          default: true
          description: Relief mode - after the relaxation, match the hole's rim to the surface's own edges within three rings of the hole (the 95th percentile of their dihedral angles) - a rim smoother than them takes back part of the first fill ring's copied heights, rim edges sharper than them are faired.
        loop_relief:
          type: string
          description: Relief mode - the hole boundary's relief (the seam's target) is the mean of its neighbours' (`neighbours`) or synthesized like a hole vertex (`synthesized`; continues patterns better, costs scans some shape).
          enum: [neighbours, synthesized]
          default: neighbours
        debug_intermediates:
          type: boolean
          default: false
          description: Keep the pipeline's intermediate meshes (for inspection; no effect on the result).
        fairing_continuity:
          type: integer
          enum: [1, 2]
          default: 1
          description: Continuity of the smooth (Liepa) fill with the surface, as CGAL's fairing_continuity. 1 fairs with the bi-Laplacian (tangent continuity); 2 with the tri-Laplacian over two outer rings (curvature continuity), which follows smooth curved surfaces more closely but carries a textured rim's curvature into the hole. Used by mode smooth and by the relief mode's initial fill.
  examples:
    QueuedJob:
      value:
        id: 0193c1a2-7b4e-7cc0-9d1e-3f2a5b6c7d8e
        state: queued
        stage: null
        progress: 0
        attempt: 0
        max_attempts: 3
        cancel_requested: false
        owner: portal
        created_at: '2026-12-13T23:40:00.000Z'
        updated_at: '2026-12-13T23:40:00.000Z'
        started_at: null
        finished_at: null
        expires_at: null
        files_deleted: false
        timings: {queued_seconds: null, run_seconds: null, stages: null}
        params:
          mode: smooth
          holes: auto
          offset_radius: null
          smoothing: {method: auto, iterations: 15, lambda: 0.5, relax_iterations: 5}
          signature: {size: 13, k: 3, metric: mixed, weight: 0.5, histogram: 0.75, spacing: null}
          search: fast
          order: spiral
          output: {format: null, binary: true}
          copy_heights: true
          height_match: true
          loop_relief: neighbours
          seam_repair: true
          debug_intermediates: false
          fairing_continuity: 1
        input:
          name: scan-01.ply
          format: ply
          bytes: 48213
          validated: true
          vertices: 621
          faces: 1102
          area: 34.5
          holes: 2
          loops:
            - {boundary_edges: 96, perimeter: 24.0, area: 36.0, centroid: [3.0, 3.0, 0.03], outer: true}
            - {boundary_edges: 12, perimeter: 3.0, area: 0.56, centroid: [1.375, 1.375, 0.03], outer: false}
          warnings: []
        report: null
        result: null
        error: null
        links: {self: /v1/jobs/0193c1a2-7b4e-7cc0-9d1e-3f2a5b6c7d8e}
    SucceededJob:
      value:
        id: 0193c1a2-7b4e-7cc0-9d1e-3f2a5b6c7d8e
        state: succeeded
        stage: null
        progress: 1
        attempt: 1
        max_attempts: 3
        cancel_requested: false
        owner: portal
        created_at: '2026-12-13T23:40:00.000Z'
        updated_at: '2026-12-13T23:40:02.120Z'
        started_at: '2026-12-13T23:40:00.050Z'
        finished_at: '2026-12-13T23:40:02.120Z'
        expires_at: '2026-12-14T23:40:02.120Z'
        files_deleted: false
        timings:
          queued_seconds: 0.05
          run_seconds: 2.07
          stages: {load: 0.02, select: 0.01, coarse_fill: 0.4, laplacian: 1.2, write: 0.03}
        params:
          mode: smooth
          holes: auto
          offset_radius: null
          smoothing: {method: auto, iterations: 15, lambda: 0.5, relax_iterations: 5}
          signature: {size: 13, k: 3, metric: mixed, weight: 0.5, histogram: 0.75, spacing: null}
          search: fast
          order: spiral
          output: {format: null, binary: true}
          copy_heights: true
          height_match: true
          loop_relief: neighbours
          seam_repair: true
          debug_intermediates: false
          fairing_continuity: 1
        input:
          name: scan-01.ply
          format: ply
          bytes: 48213
          validated: true
          vertices: 621
          faces: 1102
          area: 34.5
          holes: 1
          loops:
            - {boundary_edges: 96, perimeter: 24.0, area: 36.0, centroid: [3.0, 3.0, 0.03], outer: true}
            - {boundary_edges: 12, perimeter: 3.0, area: 0.56, centroid: [1.375, 1.375, 0.03], outer: false}
          warnings: []
        report:
          mode: smooth
          loops:
            - {boundary_edges: 96, perimeter: 24.0, area: 36.0, centroid: [3.0, 3.0, 0.03], outer: true}
            - {boundary_edges: 12, perimeter: 3.0, area: 0.56, centroid: [1.375, 1.375, 0.03], outer: false}
          holes:
            - {loop_index: 1, boundary_edges: 12, area: 0.56, offset_radius: null, vertices_added: 4, faces_added: 18, stage_times: [], warnings: [], notes: []}
          warnings: []
          notes: ['loop 0 (96 edges) is an outer boundary and is left open']
          seconds: 1.9
        result:
          href: /v1/jobs/0193c1a2-7b4e-7cc0-9d1e-3f2a5b6c7d8e/result
          format: ply
          bytes: 31877
          formats: [ply, obj, stl, off]
        error: null
        links: {self: /v1/jobs/0193c1a2-7b4e-7cc0-9d1e-3f2a5b6c7d8e}
