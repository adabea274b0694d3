openapi: 3.1.0
info:
  title: bftq policy server
  version: 0.1.0
  summary: Budgeted Fitted-Q policies over HTTP (API v1).
  description: |
    `bftq serve` answers decisions of a budgeted policy: for a state and a
    budget (an upper bound on the expected discounted cost), an action drawn
    from the policy's mixture, the budget each action passes on, and the
    policy's own estimates of reward and cost.

    An *episode* keeps the budget chain on the server: each act decides with
    the episode's budget and replaces it by the `next_budget` of the sampled
    action. The stateless `POST /v1/act` decides once, with the budget given.

    JSON in and out. Any request body is read as JSON whatever its content
    type. Every error is `{"error": {"code", "message", "details"}}`
    (`Error`): `code` is for programs, `message` for people, `details` an
    object whose fields depend on the code:

    | code | status | when | details |
    |---|---|---|---|
    | `malformed_json` | 400 | the body is not JSON (empty, truncated, a syntax error, trailing characters) | `{}` |
    | `not_found` | 404 | no such path | `{"path"}` |
    | `unknown_episode` | 404 | no episode with this id (never created, expired, forgotten, or not an id) | `{"episode_id"}` |
    | `method_not_allowed` | 405 | the path exists, not with this method; the `Allow` header lists its methods | `{"method"}` |
    | `timeout` | 408 | the request, its body included, took longer than `--request-timeout` | `{"timeout_seconds"}` |
    | `episode_ended` | 409 | acting on, deleting or giving new feedback to an episode that was ended | `{"episode_id"}` |
    | `step_conflict` | 409 | the act's `step` is neither the next step nor a retry of the last one with the same state | `{"expected", "found"}` |
    | `step_not_acted` | 409 | feedback for a step the episode has not acted yet | `{"step", "next_step"}` |
    | `feedback_conflict` | 409 | feedback for a step that has feedback with other values | `{"step"}` |
    | `payload_too_large` | 413 | the body is over `--body-limit` bytes | `{}` |
    | `invalid_value` | 422 | valid JSON, invalid values: a missing, unknown or mistyped field, a negative or non-finite budget or cost, a state of the wrong length | `{"field", "path"}` |
    | `internal` | 500 | a bug (the cause is logged, not returned) | `{}` |
    | `model_mismatch` | 409 | the episode was started on a model this server has not loaded (replicas with other models behind one balancer) | `{"episode_model", "served_model", "loaded_models"}` |
    | `unauthorized` | 401 | an admin route without `Authorization: Bearer TOKEN` (with `WWW-Authenticate: Bearer`) | `{}` |
    | `forbidden` | 403 | an admin route with another token | `{}` |
    | `unknown_model` | 404 | an admin route naming a model that is not loaded | `{"fingerprint"}` |
    | `model_in_use` | 409 | deleting the active model, the canary, or a model with live episodes | `{"fingerprint", "live_episodes"}` |
    | `invalid_model` | 422 | an uploaded model file that does not load (the loader's message) | `{}` |
    | `too_many_episodes` | 503 | `--max-episodes` live episodes already | `{"max_episodes"}` |
    | `overloaded` | 503 | `--concurrency` requests in flight already | `{}` |
    | `store_unavailable` | 503 | the episode store (Redis) cannot be reached; retry after `Retry-After` seconds | `{"retry_after_seconds"}` |

    A server may hold several models, keyed by fingerprint: new episodes
    (and stateless acts without `model`) go to the active one, or to a
    canary for its share of new episodes; every episode is decided to its
    end by the model it started on (`model_version`). The admin routes
    (`/v1/admin/...`) exist only when the server has an admin token
    (`--admin-token`), and require it as a bearer token.

    Every answer carries an `x-request-id` header: the request's own if it
    had one, else a fresh UUID. `GET` routes also answer `HEAD`.
  license:
    name: MIT
    identifier: MIT
servers:
  - url: http://127.0.0.1:8080
    description: "`bftq serve` with its default `--addr`"
tags:
  - name: service
    description: Health, metrics and the model served.
  - name: episodes
    description: Episodes whose budget chain the server keeps.
  - name: decisions
    description: One decision, no episode.
  - name: admin
    description: The models of a running server (only with `--admin-token`).

paths:
  /health:
    get:
      operationId: health
      tags: [service]
      summary: The process is up and answering.
      parameters:
        - $ref: "#/components/parameters/RequestId"
      responses:
        "200":
          description: Up.
          headers:
            x-request-id:
              $ref: "#/components/headers/RequestId"
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Health"
              example:
                status: ok
        "500":
          $ref: "#/components/responses/Internal"
        "503":
          $ref: "#/components/responses/Overloaded"

  /ready:
    get:
      operationId: ready
      tags: [service]
      summary: The server can serve, its episode store included (readiness; /health is liveness).
      parameters:
        - $ref: "#/components/parameters/RequestId"
      responses:
        "200":
          description: Ready.
          headers:
            x-request-id:
              $ref: "#/components/headers/RequestId"
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Ready"
              example:
                status: ready
                store: memory
        "500":
          $ref: "#/components/responses/Internal"
        "503":
          $ref: "#/components/responses/StoreBusy"

  /metrics:
    get:
      operationId: metrics
      tags: [service]
      summary: Prometheus metrics.
      description: |
        The text exposition format, version 0.0.4:

        | name | type | labels |
        |---|---|---|
        | `bftq_http_requests_total` | counter | `route` (the path template, or `unmatched`), `method`, `status` |
        | `bftq_http_request_duration_seconds` | histogram | `route`, `method`, `status` |
        | `bftq_live_episodes` | gauge | |
        | `bftq_decisions_total` | counter | `action` (its name) |
        | `bftq_infeasible_decisions_total` | counter | |
        | `bftq_clamped_budgets_total` | counter | |
        | `bftq_model_info` | gauge (1) | `fingerprint`, `algorithm`, `mode` |
        | `bftq_episodes_completed_total` | counter | `model` |
        | `bftq_episodes_over_budget_total` | counter | `model` |
        | `bftq_episode_overspend` | histogram | `model` |
        | `bftq_decision_log_lines_total` | counter | `kind` (`decision`, `feedback`) |
        | `bftq_decision_log_dropped_total` | counter | |
        | `bftq_decision_log_errors_total` | counter | |

        A retried episode step replays its decision: it is not counted again.
        The episode series count the episodes ended by a feedback with
        `done`: `bftq_episode_overspend` is the sum of the costs reported
        minus the episode's starting budget, `bftq_episodes_over_budget_total`
        the episodes where it is above 0. The decision-log series exist with
        `--decision-log` only.
      parameters:
        - $ref: "#/components/parameters/RequestId"
      responses:
        "200":
          description: Every metric of this server.
          headers:
            x-request-id:
              $ref: "#/components/headers/RequestId"
          content:
            text/plain; version=0.0.4; charset=utf-8:
              schema:
                type: string
              example: |
                # HELP bftq_decisions_total Decisions made (stateless and episode acts) by sampled action.
                # TYPE bftq_decisions_total counter
                bftq_decisions_total{action="move_right"} 12
                bftq_decisions_total{action="move_bottom"} 3
                bftq_decisions_total{action="dont_move"} 1

                # HELP bftq_live_episodes Episodes started and neither ended nor expired.
                # TYPE bftq_live_episodes gauge
                bftq_live_episodes 2
        "500":
          $ref: "#/components/responses/Internal"
        "503":
          $ref: "#/components/responses/Overloaded"

  /v1/model:
    get:
      operationId: model_get
      tags: [service]
      summary: The model served.
      parameters:
        - $ref: "#/components/parameters/RequestId"
      responses:
        "200":
          description: What is served, and how it was trained.
          headers:
            x-request-id:
              $ref: "#/components/headers/RequestId"
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/ModelInfo"
              example:
                model_version: 82cf3ec0e1fd70f5
                fingerprint: 82cf3ec0e1fd70f5
                state_dim: 2
                actions: [move_right, move_bottom, dont_move]
                budget_grid: [0.0, 0.25, 0.5, 0.75, 1.0]
                budget_max: 1.0
                algorithm: bftq
                gamma: 0.98
                gamma_c: 1.0
                lambda: 0.0
                mode: fitted
                models:
                  - fingerprint: 82cf3ec0e1fd70f5
                    active: true
                    share: 1.0
                    algorithm: bftq
                    state_dim: 2
                    actions: [move_right, move_bottom, dont_move]
                    loaded_at: "2026-12-12T05:37:47.864Z"
                    source: embedded
                    retiring: false
                training:
                  bftq_version: 0.1.0
                  iterations: 15
                  converged: false
                  total_seconds: 1.75
                  final_residual_r: 0.1765
                  final_residual_c: 0.1942
                  data_fingerprint: 6fa4ffef2d146f34
                  data_summary:
                    transitions: 15000
                    terminal_fraction: 0.4718
                    reward_rate: 0.0285
                    cost_rate: 0.1116
                    per_action: [5090, 4935, 4975]
                  budget_mode: axis
                  regressor:
                    kind: extra-trees
                    trees: 10
                    min_leaf: 5
                    max_depth: 0
                    candidates: 0
                    max_leaves: 1024
                    policy_max_leaves: 4096
                  seed: 1
        "500":
          $ref: "#/components/responses/Internal"
        "503":
          $ref: "#/components/responses/Overloaded"

  /v1/episodes:
    post:
      operationId: episodes_create
      tags: [episodes]
      summary: Start an episode.
      description: |
        Without a `seed`, one is drawn and returned. The draw of step `k` of
        an episode comes from stream `k` of its seed: the same seed and states
        give the same actions, in any process.
      parameters:
        - $ref: "#/components/parameters/RequestId"
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/CreateEpisodeRequest"
            example:
              budget: 0.3
              seed: 42
      responses:
        "201":
          description: Started; `Location` names it.
          headers:
            x-request-id:
              $ref: "#/components/headers/RequestId"
            Location:
              description: The episode's path.
              required: true
              schema:
                type: string
                pattern: "^/v1/episodes/[0-9a-f]{32}$"
              example: /v1/episodes/e53b0a04d0044cb8e889a9d88abcb2bf
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Episode"
              example:
                episode_id: e53b0a04d0044cb8e889a9d88abcb2bf
                budget: 0.3
                step: 0
                ended: false
                seed: 42
                model_version: 82cf3ec0e1fd70f5
                created_at: "2026-12-12T05:37:47.864Z"
                last_used_at: "2026-12-12T05:37:47.864Z"
          links:
            act:
              operationId: episodes_act
              parameters:
                id: $response.body#/episode_id
            get:
              operationId: episodes_get
              parameters:
                id: $response.body#/episode_id
            delete:
              operationId: episodes_delete
              parameters:
                id: $response.body#/episode_id
            feedback:
              operationId: episodes_feedback
              parameters:
                id: $response.body#/episode_id
        "400":
          $ref: "#/components/responses/MalformedJson"
        "408":
          $ref: "#/components/responses/Timeout"
        "413":
          $ref: "#/components/responses/PayloadTooLarge"
        "422":
          $ref: "#/components/responses/InvalidValue"
        "500":
          $ref: "#/components/responses/Internal"
        "503":
          $ref: "#/components/responses/Unavailable"

  /v1/episodes/{id}/act:
    post:
      operationId: episodes_act
      tags: [episodes]
      summary: Decide the episode's next step.
      description: |
        Decides with the episode's budget, then sets it to the decision's
        `next_budget`. With `step`, the act must be the next step, or a retry
        of the last one with the same state, which answers the same decision
        again and changes nothing (so a retried request is safe). On a model
        with price floors the first step picks the floor (the variant that
        earns most within the budget) and every later step follows it.
      parameters:
        - $ref: "#/components/parameters/EpisodeId"
        - $ref: "#/components/parameters/RequestId"
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/EpisodeActRequest"
            example:
              state: [0.0, 0.0]
              step: 0
      responses:
        "200":
          description: The decision, with the budget it was made with and its step.
          headers:
            x-request-id:
              $ref: "#/components/headers/RequestId"
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/EpisodeDecision"
              example:
                episode_id: e53b0a04d0044cb8e889a9d88abcb2bf
                budget: 0.3
                step: 0
                action: 0
                action_name: move_right
                probabilities: [1.0, 0.0, 0.0]
                next_budgets: [0.3241, 0.3, 0.3]
                next_budget: 0.3241
                expected_reward: 0.5642
                expected_cost: 0.3166
                infeasible: false
                budget_clamped: false
                budget_used: 0.3
                mode: fitted
                model_version: 82cf3ec0e1fd70f5
        "400":
          $ref: "#/components/responses/MalformedJson"
        "404":
          $ref: "#/components/responses/UnknownEpisode"
        "408":
          $ref: "#/components/responses/Timeout"
        "409":
          $ref: "#/components/responses/ActConflict"
        "413":
          $ref: "#/components/responses/PayloadTooLarge"
        "422":
          $ref: "#/components/responses/InvalidValue"
        "500":
          $ref: "#/components/responses/Internal"
        "503":
          $ref: "#/components/responses/StoreBusy"

  /v1/episodes/{id}/feedback:
    post:
      operationId: episodes_feedback
      tags: [episodes]
      summary: Report what a step played led to.
      description: |
        The reward and cost the controller observed after playing step
        `step`, which must have been acted (else 409 `step_not_acted`).
        Each step takes one feedback: the same values again answer 204 and
        change nothing, even once the episode ended (so a retried request
        is safe); other values for a step that has feedback are 409
        `feedback_conflict`. Steps may go without feedback. With `done`,
        the episode ends as `DELETE` ends it, and counts in the episode
        metrics of `/metrics` (its costs summed undiscounted, as `bftq eval`
        counts them, against its starting budget). New feedback for an
        ended episode is 409 `episode_ended`. A feedback
        counts as using the episode (its TTL starts again). With
        `--decision-log`, each feedback taken is logged (a repeat is not).
      parameters:
        - $ref: "#/components/parameters/EpisodeId"
        - $ref: "#/components/parameters/RequestId"
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/Feedback"
            example:
              step: 0
              reward: 0.0
              cost: 0.0
              next_state: [1.0, 0.0]
      responses:
        "204":
          description: Taken, or the same feedback for this step again (nothing changed).
          headers:
            x-request-id:
              $ref: "#/components/headers/RequestId"
        "400":
          $ref: "#/components/responses/MalformedJson"
        "404":
          $ref: "#/components/responses/UnknownEpisode"
        "408":
          $ref: "#/components/responses/Timeout"
        "409":
          $ref: "#/components/responses/FeedbackConflict"
        "413":
          $ref: "#/components/responses/PayloadTooLarge"
        "422":
          $ref: "#/components/responses/InvalidValue"
        "500":
          $ref: "#/components/responses/Internal"
        "503":
          $ref: "#/components/responses/StoreBusy"

  /v1/episodes/{id}:
    get:
      operationId: episodes_get
      tags: [episodes]
      summary: Read an episode.
      description: Reading an episode does not count as using it (its TTL runs on).
      parameters:
        - $ref: "#/components/parameters/EpisodeId"
        - $ref: "#/components/parameters/RequestId"
      responses:
        "200":
          description: The episode.
          headers:
            x-request-id:
              $ref: "#/components/headers/RequestId"
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Episode"
              example:
                episode_id: e53b0a04d0044cb8e889a9d88abcb2bf
                budget: 0.3241
                step: 1
                ended: false
                seed: 42
                model_version: 82cf3ec0e1fd70f5
                created_at: "2026-12-12T05:37:47.864Z"
                last_used_at: "2026-12-12T05:37:48.102Z"
        "404":
          $ref: "#/components/responses/UnknownEpisode"
        "500":
          $ref: "#/components/responses/Internal"
        "503":
          $ref: "#/components/responses/StoreBusy"
    delete:
      operationId: episodes_delete
      tags: [episodes]
      summary: End an episode.
      description: |
        The episode stops counting against `--max-episodes` at once; it is
        kept as ended until its TTL, so later calls answer 409 rather than 404.
      parameters:
        - $ref: "#/components/parameters/EpisodeId"
        - $ref: "#/components/parameters/RequestId"
      responses:
        "204":
          description: Ended.
          headers:
            x-request-id:
              $ref: "#/components/headers/RequestId"
        "404":
          $ref: "#/components/responses/UnknownEpisode"
        "409":
          $ref: "#/components/responses/EpisodeEnded"
        "500":
          $ref: "#/components/responses/Internal"
        "503":
          $ref: "#/components/responses/StoreBusy"

  /v1/act:
    post:
      operationId: act_stateless
      tags: [decisions]
      summary: One decision, no episode.
      description: |
        Draws from stream 0 of the seed: the first step of an episode with the
        same seed decides the same. Without a `seed`, one is drawn and
        returned, so that the decision can be replayed. On a model with price
        floors, a request without `floor` is an episode's first step, which
        picks one; a caller that keeps its own episode sends that `floor`
        back with every later step.
      parameters:
        - $ref: "#/components/parameters/RequestId"
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/ActRequest"
            example:
              state: [0.0, 0.0]
              budget: 0.3
              seed: 1
      responses:
        "200":
          description: The decision, with the budget and seed it was made with.
          headers:
            x-request-id:
              $ref: "#/components/headers/RequestId"
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/StatelessDecision"
              example:
                budget: 0.3
                seed: 1
                action: 0
                action_name: move_right
                probabilities: [1.0, 0.0, 0.0]
                next_budgets: [0.3241, 0.3, 0.3]
                next_budget: 0.3241
                expected_reward: 0.5642
                expected_cost: 0.3166
                infeasible: false
                budget_clamped: false
                budget_used: 0.3
                mode: fitted
                model_version: 82cf3ec0e1fd70f5
        "400":
          $ref: "#/components/responses/MalformedJson"
        "408":
          $ref: "#/components/responses/Timeout"
        "413":
          $ref: "#/components/responses/PayloadTooLarge"
        "422":
          $ref: "#/components/responses/InvalidValue"
        "500":
          $ref: "#/components/responses/Internal"
        "503":
          $ref: "#/components/responses/Overloaded"

  /v1/admin/models:
    get:
      operationId: admin_models_list
      tags: [admin]
      summary: The models loaded, with their live episodes.
      security:
        - adminToken: []
      parameters:
        - $ref: "#/components/parameters/RequestId"
      responses:
        "200":
          description: The active model, the canary, and every model loaded.
          headers:
            x-request-id:
              $ref: "#/components/headers/RequestId"
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/AdminModels"
              example:
                active: 82cf3ec0e1fd70f5
                canary:
                  fingerprint: 3f93e4dc91a46349
                  share: 0.1
                models:
                  - fingerprint: 82cf3ec0e1fd70f5
                    active: true
                    share: 0.9
                    algorithm: bftq
                    state_dim: 2
                    actions: [move_right, move_bottom, dont_move]
                    loaded_at: "2026-12-12T05:37:47.864Z"
                    source: file
                    path: models/a.bftq
                    retiring: false
                    live_episodes: 120
                  - fingerprint: 3f93e4dc91a46349
                    active: false
                    share: 0.1
                    algorithm: bftq
                    state_dim: 2
                    actions: [move_right, move_bottom, dont_move]
                    loaded_at: "2026-12-12T06:01:12.501Z"
                    source: upload
                    retiring: false
                    live_episodes: 14
        "401":
          $ref: "#/components/responses/Unauthorized"
        "403":
          $ref: "#/components/responses/Forbidden"
        "408":
          $ref: "#/components/responses/Timeout"
        "500":
          $ref: "#/components/responses/Internal"
        "503":
          $ref: "#/components/responses/StoreBusy"
    post:
      operationId: admin_models_upload
      tags: [admin]
      summary: Load a model file.
      description: |
        The body is the model file's bytes (what `bftq train` writes),
        streamed to a temporary file (at most `--admin-body-limit` bytes),
        then checked completely, as `bftq serve --model` checks a file,
        before anything changes. 201 when loaded, 200 when a model with its
        fingerprint is loaded already. The model is served from memory: a
        restart forgets it unless its file is given again.
      security:
        - adminToken: []
      parameters:
        - $ref: "#/components/parameters/RequestId"
      requestBody:
        required: true
        content:
          application/octet-stream:
            schema:
              type: string
              format: binary
      responses:
        "200":
          description: A model with this fingerprint was loaded already; nothing changed.
          headers:
            x-request-id:
              $ref: "#/components/headers/RequestId"
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/UploadedModel"
              example:
                fingerprint: 3f93e4dc91a46349
                active: false
                share: 0.0
                algorithm: bftq
                state_dim: 2
                actions: [move_right, move_bottom, dont_move]
                loaded_at: "2026-12-12T06:01:12.501Z"
                source: upload
                retiring: false
                created: false
                bytes: 10485952
        "201":
          description: "The model is loaded (not active: `PUT /v1/admin/active` makes it so)."
          headers:
            x-request-id:
              $ref: "#/components/headers/RequestId"
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/UploadedModel"
              example:
                fingerprint: 3f93e4dc91a46349
                active: false
                share: 0.0
                algorithm: bftq
                state_dim: 2
                actions: [move_right, move_bottom, dont_move]
                loaded_at: "2026-12-12T06:01:12.501Z"
                source: upload
                retiring: false
                created: true
                bytes: 10485952
        "401":
          $ref: "#/components/responses/Unauthorized"
        "403":
          $ref: "#/components/responses/Forbidden"
        "408":
          $ref: "#/components/responses/Timeout"
        "413":
          $ref: "#/components/responses/PayloadTooLarge"
        "422":
          $ref: "#/components/responses/InvalidModel"
        "500":
          $ref: "#/components/responses/Internal"
        "503":
          $ref: "#/components/responses/Overloaded"

  /v1/admin/models/{fingerprint}:
    delete:
      operationId: admin_models_delete
      tags: [admin]
      summary: Drop a model.
      description: Refused while the model is active, the canary, or has live episodes (with Redis, any replica's).
      security:
        - adminToken: []
      parameters:
        - $ref: "#/components/parameters/ModelFingerprint"
        - $ref: "#/components/parameters/RequestId"
      responses:
        "204":
          description: The model is dropped.
          headers:
            x-request-id:
              $ref: "#/components/headers/RequestId"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "403":
          $ref: "#/components/responses/Forbidden"
        "404":
          $ref: "#/components/responses/UnknownModel"
        "408":
          $ref: "#/components/responses/Timeout"
        "409":
          $ref: "#/components/responses/ModelInUse"
        "500":
          $ref: "#/components/responses/Internal"
        "503":
          $ref: "#/components/responses/StoreBusy"

  /v1/admin/active:
    put:
      operationId: admin_active_put
      tags: [admin]
      summary: Choose the model of new episodes, and a canary.
      description: |
        New episodes go to `fingerprint`, or to the canary for its `share`
        of new episodes (not of requests); stateless acts without `model`
        go to `fingerprint`. Without `canary`, there is none. Live episodes
        stay on the models they started on.
      security:
        - adminToken: []
      parameters:
        - $ref: "#/components/parameters/RequestId"
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/ActiveRequest"
            example:
              fingerprint: 82cf3ec0e1fd70f5
      responses:
        "200":
          description: The models new episodes go to from now on.
          headers:
            x-request-id:
              $ref: "#/components/headers/RequestId"
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/ActiveAnswer"
              example:
                active: 82cf3ec0e1fd70f5
                canary: null
        "400":
          $ref: "#/components/responses/MalformedJson"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "403":
          $ref: "#/components/responses/Forbidden"
        "408":
          $ref: "#/components/responses/Timeout"
        "413":
          $ref: "#/components/responses/PayloadTooLarge"
        "422":
          $ref: "#/components/responses/InvalidValue"
        "500":
          $ref: "#/components/responses/Internal"
        "503":
          $ref: "#/components/responses/Overloaded"

components:
  securitySchemes:
    adminToken:
      type: http
      scheme: bearer
      description: The server's `--admin-token` (or `BFTQ_ADMIN_TOKEN`).
  parameters:
    ModelFingerprint:
      name: fingerprint
      in: path
      required: true
      description: The model's fingerprint.
      schema:
        type: string
      example: 82cf3ec0e1fd70f5
    EpisodeId:
      name: id
      in: path
      required: true
      description: The episode's id (anything else names no episode and answers 404).
      schema:
        $ref: "#/components/schemas/EpisodeId"
      example: e53b0a04d0044cb8e889a9d88abcb2bf
    RequestId:
      name: x-request-id
      in: header
      required: false
      description: Echoed in the answer's `x-request-id`; without it the server makes one.
      schema:
        type: string
      example: 4a1f7c2e-0b9d-4c55-9d0e-2f6a3b8c1d7e

  headers:
    RequestId:
      description: The request's `x-request-id`, or a fresh UUID if it had none.
      required: true
      schema:
        type: string
      example: 60d62030-1348-4108-80ea-1a5c3736804b
    RetryAfter:
      description: "Seconds to wait before retrying (with `store_unavailable` only)."
      required: false
      schema:
        type: integer
        minimum: 0
      example: 1

  responses:
    MalformedJson:
      description: The body is not JSON (`malformed_json`).
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/MalformedJsonError"
          example:
            error:
              code: malformed_json
              message: "malformed JSON body: EOF while parsing a value at line 1 column 0"
              details: {}
    NotFound:
      description: |
        No such path (`not_found`). Any path not in this document answers it;
        it is listed here for its schema.
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/NotFoundError"
          example:
            error:
              code: not_found
              message: no route for /v2/model
              details:
                path: /v2/model
    UnknownEpisode:
      description: |
        No episode with this id (`unknown_episode`); or, with an empty id
        segment, no such path (`not_found`).
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
      content:
        application/json:
          schema:
            oneOf:
              - $ref: "#/components/schemas/UnknownEpisodeError"
              - $ref: "#/components/schemas/NotFoundError"
          example:
            error:
              code: unknown_episode
              message: unknown episode "0123456789abcdef0123456789abcdef" (never created, expired, or not an episode id)
              details:
                episode_id: 0123456789abcdef0123456789abcdef
    MethodNotAllowed:
      description: |
        The path exists but not with this method (`method_not_allowed`). Any
        method not in this document answers it on a listed path; it is listed
        here for its schema.
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
        Allow:
          description: The path's methods.
          required: true
          schema:
            type: string
          example: GET,HEAD
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/MethodNotAllowedError"
          example:
            error:
              code: method_not_allowed
              message: method PUT is not allowed on this route
              details:
                method: PUT
    Timeout:
      description: The request, reading its body included, took longer than `--request-timeout` (`timeout`).
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/TimeoutError"
          example:
            error:
              code: timeout
              message: the request took longer than 10 s
              details:
                timeout_seconds: 10.0
    ActConflict:
      description: The episode was ended (`episode_ended`), `step` is neither the next step nor a retry of the last one (`step_conflict`), or the episode runs on a model this server does not serve (`model_mismatch`).
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
      content:
        application/json:
          schema:
            oneOf:
              - $ref: "#/components/schemas/EpisodeEndedError"
              - $ref: "#/components/schemas/StepConflictError"
              - $ref: "#/components/schemas/ModelMismatchError"
          example:
            error:
              code: step_conflict
              message: "step 3 skips ahead: the next step is 1"
              details:
                expected: 1
                found: 3
    FeedbackConflict:
      description: |
        The step has not been acted yet (`step_not_acted`), it has feedback
        with other values (`feedback_conflict`), or the episode was ended
        and this is not a repeat of a feedback it took (`episode_ended`).
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
      content:
        application/json:
          schema:
            oneOf:
              - $ref: "#/components/schemas/StepNotActedError"
              - $ref: "#/components/schemas/FeedbackConflictError"
              - $ref: "#/components/schemas/EpisodeEndedError"
          example:
            error:
              code: step_not_acted
              message: "step 3 has not been acted yet: the next step to act is 1"
              details:
                step: 3
                next_step: 1
    EpisodeEnded:
      description: The episode was already ended (`episode_ended`).
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/EpisodeEndedError"
          example:
            error:
              code: episode_ended
              message: episode e53b0a04d0044cb8e889a9d88abcb2bf has already ended
              details:
                episode_id: e53b0a04d0044cb8e889a9d88abcb2bf
    PayloadTooLarge:
      description: The body is over `--body-limit` bytes (`payload_too_large`).
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/PayloadTooLargeError"
          example:
            error:
              code: payload_too_large
              message: the request body is too large
              details: {}
    InvalidValue:
      description: |
        Valid JSON, invalid values (`invalid_value`): a missing, unknown or
        mistyped field, a number out of range (a negative budget, seed or
        cost, or `1e999`), a state or `next_state` whose length is not the
        model's `state_dim`, a `floor` that is not one of the model's price
        floors (or prices λ).
        `details.field` is the top-level field at fault (null when the body
        is not an object), `details.path` where in it.
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/InvalidValueError"
          example:
            error:
              code: invalid_value
              message: "invalid state: state has 3 values, the model expects 2"
              details:
                field: state
                path: state
    Internal:
      description: A bug (`internal`); what happened is logged, not returned.
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/InternalError"
          example:
            error:
              code: internal
              message: internal server error
              details: {}
    Unauthorized:
      description: "No `Authorization: Bearer TOKEN` header (`unauthorized`)."
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
        WWW-Authenticate:
          description: "`Bearer`"
          required: true
          schema:
            type: string
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/UnauthorizedError"
          example:
            error:
              code: unauthorized
              message: "the admin API needs the header Authorization: Bearer TOKEN"
              details: {}
    Forbidden:
      description: Another token than the server's (`forbidden`).
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/ForbiddenError"
          example:
            error:
              code: forbidden
              message: wrong admin token
              details: {}
    UnknownModel:
      description: No model with this fingerprint is loaded (`unknown_model`).
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/UnknownModelError"
          example:
            error:
              code: unknown_model
              message: no model 0123456789abcdef is loaded
              details:
                fingerprint: 0123456789abcdef
    ModelInUse:
      description: The model is active, the canary, or has live episodes (`model_in_use`).
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/ModelInUseError"
          example:
            error:
              code: model_in_use
              message: "model 82cf3ec0e1fd70f5 has 12 live episodes: they end on it"
              details:
                fingerprint: 82cf3ec0e1fd70f5
                live_episodes: 12
    InvalidModel:
      description: The uploaded file is not a model this server can load (`invalid_model`); nothing changed.
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/InvalidModelError"
          example:
            error:
              code: invalid_model
              message: "the model file was refused: the uploaded model: not a bftq model file (bad magic bytes)"
              details: {}
    Overloaded:
      description: "`--concurrency` requests are in flight already (`overloaded`): retry later."
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/OverloadedError"
          example:
            error:
              code: overloaded
              message: "the server is at its limit of concurrent requests: retry later"
              details: {}
    StoreBusy:
      description: "The episode store (Redis) cannot be reached (`store_unavailable`, with `Retry-After`), or too many requests in flight (`overloaded`)."
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
        Retry-After:
          $ref: "#/components/headers/RetryAfter"
      content:
        application/json:
          schema:
            oneOf:
              - $ref: "#/components/schemas/StoreUnavailableError"
              - $ref: "#/components/schemas/OverloadedError"
          example:
            error:
              code: store_unavailable
              message: "the episode store is unavailable: retry later"
              details:
                retry_after_seconds: 1
    Unavailable:
      description: "`--max-episodes` live episodes already (`too_many_episodes`), the episode store cannot be reached (`store_unavailable`, with `Retry-After`), or too many requests in flight (`overloaded`)."
      headers:
        x-request-id:
          $ref: "#/components/headers/RequestId"
        Retry-After:
          $ref: "#/components/headers/RetryAfter"
      content:
        application/json:
          schema:
            oneOf:
              - $ref: "#/components/schemas/TooManyEpisodesError"
              - $ref: "#/components/schemas/StoreUnavailableError"
              - $ref: "#/components/schemas/OverloadedError"
          example:
            error:
              code: too_many_episodes
              message: "too many live episodes (at most 100000): end some (DELETE) or retry later"
              details:
                max_episodes: 100000

  schemas:
    Budget:
      description: An upper bound on the expected discounted cost; above the model's grid it is lowered to its top (`budget_clamped`).
      type: number
      minimum: 0
      maximum: 1.7976931348623157e+308
      examples: [0.3]
    Seed:
      description: |
        The seed of the episode's (or the decision's) random draws: an
        integer in 0..2^64-1. Written with a fraction or an exponent
        (`42.0`, `4.2e1`), it must be at most 2^53 (422 beyond).
      type: integer
      minimum: 0
      maximum: 18446744073709551615
      examples: [42]
    Count:
      description: An integer >= 0 (written with a fraction or an exponent, at most 2^53).
      type: integer
      minimum: 0
      maximum: 18446744073709551615
    EpisodeId:
      description: 128 random bits as 32 lowercase hex digits.
      type: string
      pattern: "^[0-9a-f]{32}$"
      examples: [e53b0a04d0044cb8e889a9d88abcb2bf]
    State:
      description: The state, one finite number per dimension; its length must be the model's `state_dim` (else 422).
      type: array
      items:
        type: number
        minimum: -1.7976931348623157e+308
        maximum: 1.7976931348623157e+308
      examples: [[0.0, 0.0]]
    Timestamp:
      description: RFC 3339 in UTC, with milliseconds.
      type: string
      format: date-time
      pattern: "^[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9]{2}:[0-9]{2}:[0-9]{2}\\.[0-9]{3}Z$"
      examples: ["2026-12-12T05:37:47.864Z"]
    Fingerprint:
      description: An FNV-1a fingerprint, 16 lowercase hex digits.
      type: string
      pattern: "^[0-9a-f]{16}$"
      examples: [82cf3ec0e1fd70f5]

    Health:
      type: object
      required: [status]
      additionalProperties: false
      properties:
        status:
          const: ok
    Ready:
      type: object
      required: [status, store]
      additionalProperties: false
      properties:
        status:
          const: ready
        store:
          description: Where episodes live.
          enum: [memory, redis]

    CreateEpisodeRequest:
      type: object
      required: [budget]
      additionalProperties: false
      properties:
        budget:
          $ref: "#/components/schemas/Budget"
        seed:
          description: Without one (or null), a fresh seed is drawn and returned.
          oneOf:
            - $ref: "#/components/schemas/Seed"
            - type: "null"
      examples:
        - budget: 0.3
          seed: 42
    EpisodeActRequest:
      type: object
      required: [state]
      additionalProperties: false
      properties:
        state:
          $ref: "#/components/schemas/State"
        step:
          description: The step this act is for (0-based); makes retries safe. Without one (or null), the next step.
          oneOf:
            - $ref: "#/components/schemas/Count"
            - type: "null"
      examples:
        - state: [0.0, 0.0]
          step: 0
    Feedback:
      description: What playing a step led to.
      type: object
      required: [step, reward, cost]
      additionalProperties: false
      properties:
        step:
          description: The step played (0-based), one the episode has acted.
          $ref: "#/components/schemas/Count"
        reward:
          description: The reward observed.
          type: number
          minimum: -1.7976931348623157e+308
          maximum: 1.7976931348623157e+308
        cost:
          description: The cost observed (422 if negative).
          type: number
          minimum: 0
          maximum: 1.7976931348623157e+308
        next_state:
          description: The state the step led to; its length must be the model's `state_dim` (else 422). Without one (or null), none.
          oneOf:
            - $ref: "#/components/schemas/State"
            - type: "null"
        done:
          description: The episode ended with this step; the feedback ends it.
          type: boolean
          default: false
      examples:
        - step: 1
          reward: 1.0
          cost: 0.5
          done: true
    ActRequest:
      type: object
      required: [state, budget]
      additionalProperties: false
      properties:
        state:
          $ref: "#/components/schemas/State"
        budget:
          $ref: "#/components/schemas/Budget"
        seed:
          description: Without one (or null), a fresh seed is drawn and returned.
          oneOf:
            - $ref: "#/components/schemas/Seed"
            - type: "null"
        floor:
          description: |
            The price floor to follow: one of the model's (`price_floors` of
            `GET /v1/model`; 0 for a model without floors; for a Lagrangian
            model one of its `lambdas`), as the `floor` of the episode's first
            decision named it. Without one (or null), the decision is an
            episode's first step, which picks the floor (a Lagrangian model
            draws it). Any other value is a 422 naming `floor`. On a
            Lagrangian model 0 is the price λ = 0 (reward alone, the cost
            ignored), not a plain budgeted policy: send back the `floor` the
            first step named.
          oneOf:
            - type: number
              minimum: 0
            - type: "null"
        model:
          description: The fingerprint of a loaded model (`models` of `GET /v1/model`); without one (or null), the active model. Any other is a 422 naming `model`.
          oneOf:
            - type: string
            - type: "null"
      examples:
        - state: [0.0, 0.0]
          budget: 0.3
          seed: 1

    Episode:
      type: object
      required: [episode_id, budget, step, ended, seed, model_version, created_at, last_used_at]
      additionalProperties: false
      properties:
        episode_id:
          $ref: "#/components/schemas/EpisodeId"
        budget:
          description: The budget the next act is decided with.
          type: number
          minimum: 0
        step:
          description: The next step (the number of acts so far).
          $ref: "#/components/schemas/Count"
        ended:
          type: boolean
        seed:
          $ref: "#/components/schemas/Seed"
        model_version:
          description: The fingerprint of the model the episode runs on.
          $ref: "#/components/schemas/Fingerprint"
        created_at:
          $ref: "#/components/schemas/Timestamp"
        last_used_at:
          description: The last create, act, retry, feedback or end (a read does not count; with Redis, the last act that moved the episode on).
          $ref: "#/components/schemas/Timestamp"
        floor:
          description: Models with price floors (or Lagrangian ones, the price λ) only, once the first step is played — the floor it picked, which every later step follows.
          type: number
          minimum: 0

    Decision:
      description: What the policy decides for a state and a budget (also `bftq act`).
      type: object
      required:
        - action
        - action_name
        - probabilities
        - next_budgets
        - next_budget
        - expected_reward
        - expected_cost
        - infeasible
        - budget_clamped
        - budget_used
        - mode
      properties:
        action:
          description: The sampled action's index.
          $ref: "#/components/schemas/Count"
        action_name:
          description: The sampled action's name.
          type: string
        probabilities:
          description: One probability per action, summing to 1.
          type: array
          minItems: 1
          items:
            type: number
            minimum: 0
            maximum: 1
        next_budgets:
          description: One budget per action, passed on if that action is taken (an action the policy does not play passes the current budget).
          type: array
          minItems: 1
          items:
            type: number
            minimum: 0
        next_budget:
          description: The budget passed on with the sampled action.
          type: number
          minimum: 0
        expected_reward:
          description: The policy's estimate of Q_r at this state and budget.
          type: number
        expected_cost:
          description: The policy's estimate of Q_c at this state and budget.
          type: number
        infeasible:
          description: No action is expected to meet the budget; the safest one is played.
          type: boolean
        budget_clamped:
          description: The budget was above the model's grid and lowered to its top.
          type: boolean
        budget_used:
          description: The budget the decision was made for (after clamping).
          type: number
          minimum: 0
        mode:
          description: "`fitted` or `hull` (BFTQ, as `--mode` says; an episode's first step on a model with price floors is always `hull`), `greedy` (FTQ), `lagrange` (a Lagrangian model, in either server mode)."
          enum: [fitted, hull, greedy, lagrange]
        floor:
          description: |
            Models trained with price floors only: the floor of the variant
            that decided. Past an episode's first step, that variant never
            buys reward at less than this much per unit of expected cost.
            The first step picks it (the variant that earns most within the
            budget); the episode keeps it, and a stateless caller passes it
            back as the request's `floor`.
            Lagrangian models (`algorithm: lagrange`): the price λ whose
            greedy policy decided. The first step draws it from the mixture
            of the two prices that bracket the budget on the hull of their
            estimates at this state; the episode keeps it, and every later
            decision is that price's greedy action, with the budget passed on
            unchanged (the budget holds for the episode's expected cost,
            in expectation over the first step's draw).
          type: number
          minimum: 0
    StatelessDecision:
      description: A decision with the budget and seed it was made with.
      type: object
      allOf:
        - $ref: "#/components/schemas/Decision"
      required: [budget, seed, model_version]
      properties:
        budget:
          description: The budget asked for (before clamping).
          type: number
          minimum: 0
        seed:
          $ref: "#/components/schemas/Seed"
        model_version:
          description: The fingerprint of the model that decided.
          $ref: "#/components/schemas/Fingerprint"
      unevaluatedProperties: false
    EpisodeDecision:
      description: A decision of an episode's step, with the budget it was made with.
      type: object
      allOf:
        - $ref: "#/components/schemas/Decision"
      required: [episode_id, budget, step, model_version]
      properties:
        episode_id:
          $ref: "#/components/schemas/EpisodeId"
        budget:
          description: The episode's budget before this act (before clamping).
          type: number
          minimum: 0
        step:
          description: This act's step, 0-based.
          $ref: "#/components/schemas/Count"
        model_version:
          description: The fingerprint of the episode's model, which decided (the model it started on).
          $ref: "#/components/schemas/Fingerprint"
      unevaluatedProperties: false

    ModelInfo:
      type: object
      required:
        - model_version
        - fingerprint
        - state_dim
        - actions
        - budget_grid
        - budget_max
        - algorithm
        - gamma
        - gamma_c
        - lambda
        - mode
        - models
        - training
      additionalProperties: false
      properties:
        model_version:
          description: The model's fingerprint (episodes carry it).
          $ref: "#/components/schemas/Fingerprint"
        fingerprint:
          $ref: "#/components/schemas/Fingerprint"
        state_dim:
          description: The length of every state.
          $ref: "#/components/schemas/Count"
        actions:
          description: The action names, by index.
          type: array
          minItems: 1
          items:
            type: string
        budget_grid:
          description: The budgets the Q-functions were fitted at, increasing from 0.
          type: array
          minItems: 1
          items:
            type: number
            minimum: 0
        budget_max:
          description: The top of the grid; larger budgets are clamped to it (BFTQ). FTQ and Lagrangian models have the grid `[0]` and never clamp.
          type: number
          minimum: 0
        price_floors:
          description: |
            Models trained with price floors (`bftq train --floors`) only:
            the floors a decision can follow, increasing, 0 (the plain BFTQ
            policy) first.
          type: array
          minItems: 1
          items:
            type: number
            minimum: 0
        lambdas:
          description: |
            Lagrangian models (`bftq train --algo lagrange`) only: the prices
            λ a decision can follow, increasing, one FTQ(λ) policy each.
          type: array
          minItems: 1
          items:
            type: number
            minimum: 0
        algorithm:
          enum: [bftq, ftq, lagrange]
        gamma:
          description: The reward discount.
          type: number
        gamma_c:
          description: The cost discount.
          type: number
        lambda:
          description: FTQ's cost weight (reward - lambda * cost); 0 for BFTQ and Lagrangian models (whose prices are `lambdas`).
          type: number
        mode:
          description: The execution mode of every decision of this server (`--mode`) on a BFTQ model; FTQ and Lagrangian models decide the same in both (their decisions' `mode` is `greedy` or `lagrange`).
          enum: [fitted, hull]
        models:
          description: Every model loaded; the fields above describe the active one.
          type: array
          minItems: 1
          items:
            $ref: "#/components/schemas/LoadedModel"
        training:
          $ref: "#/components/schemas/TrainingInfo"
    LoadedModel:
      type: object
      required: [fingerprint, active, share, algorithm, state_dim, actions, loaded_at, source, retiring]
      properties:
        fingerprint:
          $ref: "#/components/schemas/Fingerprint"
        active:
          description: New episodes (but a canary's share) and stateless acts without `model` go to it.
          type: boolean
        share:
          description: The share of new episodes it gets.
          type: number
          minimum: 0
          maximum: 1
        algorithm:
          enum: [bftq, ftq, lagrange]
        state_dim:
          $ref: "#/components/schemas/Count"
        actions:
          type: array
          minItems: 1
          items:
            type: string
        loaded_at:
          $ref: "#/components/schemas/Timestamp"
        source:
          description: "`embedded` (built in), `file` (`--model`), `dir` (`--models DIR`) or `upload`."
          enum: [embedded, file, dir, upload]
        path:
          description: The file it was loaded from (`file` and `dir`).
          type: string
        retiring:
          description: Its file left `--models DIR`; it is dropped once no episode runs on it.
          type: boolean
    AdminModel:
      type: object
      allOf:
        - $ref: "#/components/schemas/LoadedModel"
      required: [live_episodes]
      properties:
        live_episodes:
          description: Live episodes on it (with Redis, every replica's).
          $ref: "#/components/schemas/Count"
      unevaluatedProperties: false
    AdminModels:
      type: object
      required: [active, canary, models]
      additionalProperties: false
      properties:
        active:
          $ref: "#/components/schemas/Fingerprint"
        canary:
          oneOf:
            - $ref: "#/components/schemas/Canary"
            - type: "null"
        models:
          type: array
          minItems: 1
          items:
            $ref: "#/components/schemas/AdminModel"
    UploadedModel:
      type: object
      allOf:
        - $ref: "#/components/schemas/LoadedModel"
      required: [created, bytes]
      properties:
        created:
          description: Whether the upload loaded it (false when it was loaded already).
          type: boolean
        bytes:
          description: The size of the file received.
          $ref: "#/components/schemas/Count"
      unevaluatedProperties: false
    Canary:
      type: object
      required: [fingerprint, share]
      additionalProperties: false
      properties:
        fingerprint:
          type: string
        share:
          description: The share of new episodes sent to it.
          type: number
          minimum: 0
          maximum: 1
    ActiveRequest:
      type: object
      required: [fingerprint]
      additionalProperties: false
      properties:
        fingerprint:
          description: A loaded model.
          type: string
        canary:
          oneOf:
            - $ref: "#/components/schemas/Canary"
            - type: "null"
      examples:
        - fingerprint: 82cf3ec0e1fd70f5
          canary:
            fingerprint: 3f93e4dc91a46349
            share: 0.1
    ActiveAnswer:
      type: object
      required: [active, canary]
      additionalProperties: false
      properties:
        active:
          type: string
        canary:
          oneOf:
            - $ref: "#/components/schemas/Canary"
            - type: "null"
    TrainingInfo:
      type: object
      required:
        - bftq_version
        - iterations
        - converged
        - total_seconds
        - final_residual_r
        - final_residual_c
        - data_fingerprint
        - data_summary
        - budget_mode
        - regressor
        - seed
      additionalProperties: false
      properties:
        bftq_version:
          description: The bftq version that trained the model.
          type: string
        iterations:
          $ref: "#/components/schemas/Count"
        converged:
          type: boolean
        total_seconds:
          type: number
          minimum: 0
        final_residual_r:
          description: The Bellman residual of Q_r at the last iteration (null without iterations).
          type: [number, "null"]
        final_residual_c:
          description: The Bellman residual of Q_c at the last iteration (null without iterations).
          type: [number, "null"]
        data_fingerprint:
          $ref: "#/components/schemas/Fingerprint"
        data_summary:
          $ref: "#/components/schemas/DataSummary"
        budget_mode:
          description: How budgets enter the regressors.
          enum: [feature, axis]
        regressor:
          $ref: "#/components/schemas/Regressor"
        seed:
          $ref: "#/components/schemas/Seed"
    DataSummary:
      type: object
      required: [transitions, terminal_fraction, reward_rate, cost_rate, per_action]
      additionalProperties: false
      properties:
        transitions:
          $ref: "#/components/schemas/Count"
        terminal_fraction:
          type: number
          minimum: 0
          maximum: 1
        reward_rate:
          description: Mean reward per transition.
          type: number
        cost_rate:
          description: Mean cost per transition.
          type: number
        per_action:
          description: Transitions per action index.
          type: array
          items:
            $ref: "#/components/schemas/Count"
    Regressor:
      type: object
      required: [kind, trees, min_leaf, max_depth, candidates]
      additionalProperties: false
      properties:
        kind:
          enum: [tree, extra-trees]
        trees:
          $ref: "#/components/schemas/Count"
        min_leaf:
          $ref: "#/components/schemas/Count"
        max_depth:
          description: 0 is unlimited.
          $ref: "#/components/schemas/Count"
        candidates:
          description: Candidate splits per node for extra-trees (0 is one per feature).
          $ref: "#/components/schemas/Count"
        max_leaves:
          description: >-
            Leaves per tree of the Q-functions at most (trees that would grow
            more are grown best first). Absent for a model trained without a
            cap.
          $ref: "#/components/schemas/Count"
        policy_max_leaves:
          description: >-
            Leaves per tree of the π and b forests at most (0 is no cap).
            Absent for a model whose π and b had the Q-functions' cap.
          $ref: "#/components/schemas/Count"

    ErrorCode:
      type: string
      enum:
        - malformed_json
        - not_found
        - unknown_episode
        - method_not_allowed
        - timeout
        - episode_ended
        - step_conflict
        - step_not_acted
        - feedback_conflict
        - payload_too_large
        - invalid_value
        - internal
        - too_many_episodes
        - overloaded
        - model_mismatch
        - store_unavailable
        - unauthorized
        - forbidden
        - unknown_model
        - model_in_use
        - invalid_model
    Error:
      description: Every error answer.
      type: object
      required: [error]
      additionalProperties: false
      properties:
        error:
          type: object
          required: [code, message, details]
          additionalProperties: false
          properties:
            code:
              $ref: "#/components/schemas/ErrorCode"
            message:
              description: For people; may change.
              type: string
              minLength: 1
            details:
              description: More about the error, by code; `{}` when there is nothing more.
              type: object
      examples:
        - error:
            code: invalid_value
            message: "invalid budget: must be a finite number >= 0, found -1"
            details:
              field: budget
              path: budget
    NoDetails:
      type: object
      maxProperties: 0
    MalformedJsonError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: malformed_json
                details:
                  $ref: "#/components/schemas/NoDetails"
    NotFoundError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: not_found
                details:
                  type: object
                  required: [path]
                  additionalProperties: false
                  properties:
                    path:
                      type: string
    UnknownEpisodeError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: unknown_episode
                details:
                  type: object
                  required: [episode_id]
                  additionalProperties: false
                  properties:
                    episode_id:
                      description: The id as given (shortened past 64 characters).
                      type: string
    MethodNotAllowedError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: method_not_allowed
                details:
                  type: object
                  required: [method]
                  additionalProperties: false
                  properties:
                    method:
                      type: string
    TimeoutError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: timeout
                details:
                  type: object
                  required: [timeout_seconds]
                  additionalProperties: false
                  properties:
                    timeout_seconds:
                      type: number
                      exclusiveMinimum: 0
    EpisodeEndedError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: episode_ended
                details:
                  type: object
                  required: [episode_id]
                  additionalProperties: false
                  properties:
                    episode_id:
                      $ref: "#/components/schemas/EpisodeId"
    StepConflictError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: step_conflict
                details:
                  type: object
                  required: [expected, found]
                  additionalProperties: false
                  properties:
                    expected:
                      description: The next step.
                      $ref: "#/components/schemas/Count"
                    found:
                      description: The request's step.
                      $ref: "#/components/schemas/Count"
    StepNotActedError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: step_not_acted
                details:
                  type: object
                  required: [step, next_step]
                  additionalProperties: false
                  properties:
                    step:
                      description: The feedback's step.
                      $ref: "#/components/schemas/Count"
                    next_step:
                      description: The episode's next step to act (feedback is taken for the steps before it).
                      $ref: "#/components/schemas/Count"
    FeedbackConflictError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: feedback_conflict
                details:
                  type: object
                  required: [step]
                  additionalProperties: false
                  properties:
                    step:
                      description: The step that has other feedback.
                      $ref: "#/components/schemas/Count"
    PayloadTooLargeError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: payload_too_large
                details:
                  $ref: "#/components/schemas/NoDetails"
    InvalidValueError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: invalid_value
                details:
                  type: object
                  required: [field, path]
                  additionalProperties: false
                  properties:
                    field:
                      description: The top-level field at fault (`state`, `budget`, `seed`, `step`, `floor`, `reward`, `cost`, `next_state`, `done`, or an unknown one); null when the body is not an object.
                      type: [string, "null"]
                    path:
                      description: Where in the field (`state[1]`); null when the body is not an object.
                      type: [string, "null"]
    InternalError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: internal
                details:
                  $ref: "#/components/schemas/NoDetails"
    TooManyEpisodesError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: too_many_episodes
                details:
                  type: object
                  required: [max_episodes]
                  additionalProperties: false
                  properties:
                    max_episodes:
                      $ref: "#/components/schemas/Count"
    ModelMismatchError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: model_mismatch
                details:
                  type: object
                  required: [episode_model, served_model, loaded_models]
                  additionalProperties: false
                  properties:
                    episode_model:
                      description: The fingerprint of the model the episode was started on.
                      type: string
                    served_model:
                      description: The fingerprint of this server's active model.
                      type: string
                    loaded_models:
                      description: The fingerprints of every model this server has loaded.
                      type: array
                      items:
                        type: string
    StoreUnavailableError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: store_unavailable
                details:
                  type: object
                  required: [retry_after_seconds]
                  additionalProperties: false
                  properties:
                    retry_after_seconds:
                      $ref: "#/components/schemas/Count"
    OverloadedError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: overloaded
                details:
                  $ref: "#/components/schemas/NoDetails"
    UnauthorizedError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: unauthorized
                details:
                  $ref: "#/components/schemas/NoDetails"
    ForbiddenError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: forbidden
                details:
                  $ref: "#/components/schemas/NoDetails"
    UnknownModelError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: unknown_model
                details:
                  type: object
                  required: [fingerprint]
                  additionalProperties: false
                  properties:
                    fingerprint:
                      type: string
    ModelInUseError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: model_in_use
                details:
                  type: object
                  required: [fingerprint, live_episodes]
                  additionalProperties: false
                  properties:
                    fingerprint:
                      type: string
                    live_episodes:
                      $ref: "#/components/schemas/Count"
    InvalidModelError:
      allOf:
        - $ref: "#/components/schemas/Error"
        - properties:
            error:
              properties:
                code:
                  const: invalid_model
                details:
                  $ref: "#/components/schemas/NoDetails"
