openapi: 3.0.3
info:
  title: fastcal stroke service
  version: "1"
  description: >
    The controller's query of FAST's open-loop control database (docs/service.md).
    Angles in degrees, temperatures in degC, strokes in m, times in s. Strokes are in
    table order (GET /v1/info actuator_ids). Fields may be added to v1 answers;
    clients ignore unknown fields.
servers:
  - url: http://127.0.0.1:8573
security:
  - {}
  - bearer: []
paths:
  /v1/query:
    get:
      summary: One query from the query string
      parameters:
        - {name: azimuth_deg, in: query, required: true, schema: {type: number, minimum: -720, maximum: 720}}
        - {name: zenith_deg, in: query, required: true, schema: {type: number, minimum: 0, maximum: 90}}
        - {name: temperature_c, in: query, required: true, schema: {type: number, minimum: -1000, maximum: 1000}}
        - {name: method, in: query, schema: {$ref: '#/components/schemas/Method'}}
        - {name: weights, in: query, schema: {type: boolean}}
        - {name: stream, in: query, schema: {$ref: '#/components/schemas/StreamId'}}
        - {name: time_s, in: query, schema: {type: number}}
        - {name: motion, in: query, schema: {$ref: '#/components/schemas/Motion'}}
      responses: &queryResponses
        '200':
          description: The answer, status ok
          headers: &identityHeaders
            X-Fastcal-Status: {schema: {$ref: '#/components/schemas/Status'}}
            X-Fastcal-Flags: {description: 'comma-separated flag names, or none', schema: {type: string}}
            X-Fastcal-Database: {schema: {type: string}}
            X-Fastcal-Model-Sha256: {schema: {type: string}}
            X-Fastcal-Layout-Sha256: {schema: {type: string}}
            X-Fastcal-Created-Utc: {schema: {type: string}}
            X-Fastcal-Generation: {schema: {type: integer}}
            X-Fastcal-Actuators: {schema: {type: integer}}
            X-Request-Id: {schema: {type: string}}
          content:
            application/json: {schema: {$ref: '#/components/schemas/Answer'}}
            application/octet-stream:
              schema: {type: string, format: binary, description: 'num_actuators float64 little-endian strokes [m]'}
        '400': {$ref: '#/components/responses/Error'}
        '401': {$ref: '#/components/responses/Error'}
        '406': {$ref: '#/components/responses/Error'}
        '413': {$ref: '#/components/responses/Error'}
        '415': {$ref: '#/components/responses/Error'}
        '422':
          description: Refused (status other than ok); no strokes
          content:
            application/json: {schema: {$ref: '#/components/schemas/Answer'}}
        '431': {$ref: '#/components/responses/Error'}
    post:
      summary: One query, with an optional speed check
      requestBody:
        required: true
        content:
          application/json: {schema: {$ref: '#/components/schemas/Query'}}
      responses: *queryResponses
  /v1/query/batch:
    post:
      summary: Up to max_batch queries, answered by one database
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              required: [queries]
              properties:
                queries:
                  type: array
                  minItems: 1
                  maxItems: 256
                  items: {$ref: '#/components/schemas/Point'}
                weights: {type: boolean}
      responses:
        '200':
          description: One answer per query, in order
          headers: *identityHeaders
          content:
            application/json:
              schema:
                type: object
                properties:
                  results: {type: array, items: {$ref: '#/components/schemas/Answer'}}
                  count: {type: integer}
                  num_actuators: {type: integer}
                  database: {$ref: '#/components/schemas/Identity'}
                  request_id: {type: string}
            application/octet-stream:
              schema: {type: string, format: binary, description: 'count x num_actuators float64 LE; NaN rows for refused items'}
        '400': {$ref: '#/components/responses/Error'}
        '413': {$ref: '#/components/responses/Error'}
        '503': {$ref: '#/components/responses/Error'}
  /v1/info:
    get:
      summary: The database in service, its limits and the service's
      responses:
        '200':
          description: Info
          content:
            application/json:
              schema:
                type: object
                properties:
                  api: {type: string, enum: [v1]}
                  database: {$ref: '#/components/schemas/Identity'}
                  database_details: {type: object}
                  limits: {$ref: '#/components/schemas/Limits'}
                  service: {type: object}
                  last_reload: {type: string}
                  actuator_ids: {type: array, items: {type: string}}
                  request_id: {type: string}
  /v1/reload:
    post:
      summary: Open, verify and swap in a database from --db-dir
      requestBody:
        required: false
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              properties:
                file: {type: string, description: 'plain file name in --db-dir (default: the current one)'}
                force: {type: boolean, description: 'accept another model name'}
                allow_failed: {type: boolean, description: 'accept failed entries'}
      responses:
        '200':
          description: Swapped in
          content:
            application/json:
              schema:
                type: object
                properties:
                  ok: {type: boolean}
                  message: {type: string}
                  database: {$ref: '#/components/schemas/Identity'}
                  open_s: {type: number}
                  verify_s: {type: number}
                  total_s: {type: number}
        '400': {$ref: '#/components/responses/Error'}
        '403': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
        '409': {$ref: '#/components/responses/Error'}
        '422': {$ref: '#/components/responses/Error'}
  /healthz:
    get:
      summary: Liveness
      responses:
        '200': {description: live}
  /readyz:
    get:
      summary: Readiness (a database is open)
      responses:
        '200': {description: ready, with the identity}
        '503': {$ref: '#/components/responses/Error'}
  /metrics:
    get:
      summary: Prometheus text format 0.0.4
      responses:
        '200':
          description: Counters and histograms
          content:
            text/plain: {schema: {type: string}}
components:
  securitySchemes:
    bearer: {type: http, scheme: bearer, description: 'required when the server has --token-file'}
  responses:
    Error:
      description: An error, with a message naming what is wrong
      content:
        application/json:
          schema:
            type: object
            properties:
              error:
                type: object
                properties:
                  status: {type: integer}
                  reason: {type: string}
                  message: {type: string}
                  request_id: {type: string}
  schemas:
    Method: {type: string, enum: [improved, initial, edge-model], default: improved}
    Motion: {type: string, enum: [tracking, slewing], default: tracking}
    StreamId: {type: string, pattern: '^[A-Za-z0-9._-]{1,64}$'}
    Status:
      type: string
      enum: [ok, outside_cap, outside_layout, temperature_out_of_range, invalid_input, failed_entries, stroke_out_of_range, speed_limit]
    Point:
      type: object
      additionalProperties: false
      required: [azimuth_deg, zenith_deg, temperature_c]
      properties:
        azimuth_deg: {type: number, minimum: -720, maximum: 720}
        zenith_deg: {type: number, minimum: 0, maximum: 90}
        temperature_c: {type: number, minimum: -1000, maximum: 1000}
        method: {$ref: '#/components/schemas/Method'}
    Query:
      type: object
      additionalProperties: false
      required: [azimuth_deg, zenith_deg, temperature_c]
      properties:
        azimuth_deg: {type: number, minimum: -720, maximum: 720}
        zenith_deg: {type: number, minimum: 0, maximum: 90}
        temperature_c: {type: number, minimum: -1000, maximum: 1000}
        method: {$ref: '#/components/schemas/Method'}
        weights: {type: boolean, default: false}
        motion: {$ref: '#/components/schemas/Motion'}
        time_s: {type: number, description: 'time of this command (required with previous)'}
        stream: {$ref: '#/components/schemas/StreamId'}
        previous:
          type: object
          additionalProperties: false
          required: [strokes_m, time_s]
          properties:
            strokes_m: {type: array, items: {type: number}, description: 'one per actuator, table order'}
            time_s: {type: number}
    Identity:
      type: object
      properties:
        file: {type: string}
        model_name: {type: string}
        model_sha256: {type: string}
        layout_sha256: {type: string}
        created_utc: {type: string}
        generation: {type: integer, description: '0 at start, +1 per reload'}
    Limits:
      type: object
      properties:
        stroke_min_m: {type: number}
        stroke_max_m: {type: number}
        stroke_source: {type: string, enum: [model, options]}
        speed_tracking_max_m_per_s: {type: number}
        speed_slewing_max_m_per_s: {type: number}
        speed_source: {type: string, enum: [model, options]}
    Answer:
      type: object
      required: [status, ok, message, flags]
      properties:
        status: {$ref: '#/components/schemas/Status'}
        ok: {type: boolean}
        message: {type: string}
        query: {type: object}
        flags:
          type: object
          properties:
            any_released: {type: boolean}
            any_failed: {type: boolean}
            rim_sliver: {type: boolean}
            stroke_out_of_range: {type: boolean}
            speed_above_tracking: {type: boolean}
            speed_above_slewing: {type: boolean}
        out_of_range:
          type: object
          properties:
            count: {type: integer}
            first: {type: array, items: {type: object, properties: {index: {type: integer}, id: {type: string}, stroke_m: {type: number}}}}
        speed:
          type: object
          properties:
            max_m_per_s: {type: number}
            actuator_index: {type: integer}
            dt_s: {type: number}
            motion: {$ref: '#/components/schemas/Motion'}
            limit_m_per_s: {type: number}
            tracking_max_m_per_s: {type: number}
            slewing_max_m_per_s: {type: number}
        triangle: {type: integer}
        point_ids: {type: array, items: {type: integer}}
        spatial_weights: {type: array, items: {type: number}}
        temperature_weights: {type: array, items: {type: number}}
        strokes_m: {type: array, items: {type: number}, description: 'only when ok'}
        num_actuators: {type: integer}
        database: {$ref: '#/components/schemas/Identity'}
        request_id: {type: string}
