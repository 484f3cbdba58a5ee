# Sourced by the protocol scripts (run_protocols.sh, reproduce.sh, deployment_results.sh); needs OUT (output
# dir) and N (env.num_envs) set.
# run NAME MODULE ARGS...: `python -m MODULE ARGS` with its run dir OUT/NAME and its log OUT/NAME.log; prints
# NAME, its wall time and the command's last stdout line (its JSON summary). A failure prints the end of the
# log and ends the calling script (exit 1).
# lane NAME MODULE ARGS...: the same run in the background, at most LANES at once (it waits for a free lane);
# lanes_wait: wait for every lane. A failing lane ends the script (exit 1) and stops the others.
# LANES (default 2): on 2 cores two evaluations side by side take 0.74x the time of the two one after the
# other (one's physics fills the other's main-process gaps; three: no faster; docs/performance.md), and each
# then runs its scenes in one worker (WORKERS, default 1 with lanes, else 2). Outcomes do not depend on either.
# EXTRA_ARGS: overrides added to every command (smoke tests: EXTRA_ARGS=env.episode_s=1.0).
LANES=${LANES:-2}
WORKERS=${WORKERS:-$([ "$LANES" -gt 1 ] && echo 1 || echo 2)}
_LANE_PIDS=()

run() {
    local name=$1; shift
    local t0=$SECONDS
    mkdir -p "$(dirname "$OUT/$name")"
    python -m "$@" env.num_envs="$N" env.num_workers="$WORKERS" hydra.run.dir="$OUT/$name" eval.progress=false \
        ${EXTRA_ARGS:-} > "$OUT/$name.log" 2>&1 \
        || { echo "error: $name failed, see $OUT/$name.log:" >&2; tail -n 3 "$OUT/$name.log" >&2; exit 1; }
    echo "$name: $((SECONDS - t0)) s  $(tail -n 1 "$OUT/$name.log" | cut -c1-160)"
}

_lanes_stop() {   # a lane failed: stop the others (their scene workers exit with them) and end the script
    local pid
    for pid in "${_LANE_PIDS[@]}"; do pkill -TERM -P "$pid" 2>/dev/null || true; kill "$pid" 2>/dev/null || true; done
    wait 2>/dev/null || true
    exit 1
}

# Not `wait -n PIDS`: a lane that ends while bash runs another command leaves bash's job table at once (its
# status kept aside), and `wait -n` then fails on its pid with "no such job" (bash 5.2; two lanes ending
# together ended a whole run so). `wait PID` still finds that status, so the lanes are polled.
LANE_POLL_S=0.2
_lane_reap() {   # wait for the next lane to end (its status checked), and drop it from the list
    local ended="" pid alive=()
    while [ -z "$ended" ]; do
        for pid in "${_LANE_PIDS[@]}"; do kill -0 "$pid" 2>/dev/null || { ended=$pid; break; }; done
        [ -n "$ended" ] || sleep "$LANE_POLL_S"
    done
    wait "$ended" || _lanes_stop
    for pid in "${_LANE_PIDS[@]}"; do [ "$pid" = "$ended" ] || alive+=("$pid"); done
    _LANE_PIDS=("${alive[@]}")
}

lane() {
    while [ "${#_LANE_PIDS[@]}" -ge "$LANES" ]; do _lane_reap; done
    run "$@" &
    _LANE_PIDS+=("$!")
}

lanes_wait() {
    while [ "${#_LANE_PIDS[@]}" -gt 0 ]; do _lane_reap; done
}
