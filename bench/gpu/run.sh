#!/bin/bash
# The GPU benchmark of the Vulkan casters, in one device call: correctness
# against the exact reference and timings of every vk-* caster and
# precision on menger:5 at 1024x768 (median of 30 frames after a warm-up),
# cpu-single on the same machine for the ratio, work-group sizes, and the
# larger scenes of the performance issue. Prints a table last; full JSON
# lines go to $OUT/results.jsonl.
#
# Run from the repository root on the device machine, with the release
# xtask binary at .gpu/xtask (built on the development machine) and the
# Vulkan loader .debs in .gl/ (see bench/gpu/README.md).
set -u
for f in .gl/*.deb; do dpkg -x "$f" /; done
ldconfig
if ! ldconfig -p | grep -q libvulkan.so.1; then echo "no Vulkan loader"; fi
X=${XTASK:-.gpu/xtask}
OUT=${OUT:-/tmp/gpu-out}
mkdir -p "$OUT"
: >"$OUT/results.jsonl"
nvidia-smi --query-gpu=name,clocks.sm,clocks.mem,temperature.gpu --format=csv 2>/dev/null | tee "$OUT/gpu.txt"
if ! "$X" devices >"$OUT/devices.txt" 2>&1; then
    export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
    "$X" devices >"$OUT/devices.txt" 2>&1
fi
cat "$OUT/devices.txt"
THREADS=$(nproc)

# run LABEL TIMEOUT ARGS...: one render, its JSON line tagged with LABEL.
run() {
    local label=$1 limit=$2
    shift 2
    local line
    # BUDGET=S: no run starts after S seconds of the script, so the table
    # still prints inside the device call's limit.
    if [ -n "${BUDGET:-}" ] && [ $((SECONDS + limit)) -gt "$BUDGET" ]; then
        echo "{\"label\":\"$label\",\"r\":{\"error\":\"skipped: BUDGET\"}}" >>"$OUT/results.jsonl"
        return
    fi
    # The SM clock sampled every 100 ms through the run (the suspect of
    # the slow first processes of the sixteenth session): min/median/max.
    local clocks="" poller=""
    if command -v nvidia-smi >/dev/null; then
        clocks=$(mktemp)
        nvidia-smi --query-gpu=clocks.sm --format=csv,noheader,nounits -lms 100 >"$clocks" 2>/dev/null &
        poller=$!
    fi
    line=$(timeout "$limit" "${X}" render "$@" --json 2>>"$OUT/stderr.log" | tail -1)
    if [ -z "$line" ]; then line='{"error":"failed or timed out"}'; fi
    local sm="null"
    if [ -n "$poller" ]; then
        kill "$poller" 2>/dev/null
        wait "$poller" 2>/dev/null
        sm=$(sort -n "$clocks" | awk '{v[NR]=$1} END {if (NR) printf "[%d,%d,%d]", v[1], v[int((NR+1)/2)], v[NR]; else printf "null"}')
        rm -f "$clocks"
    fi
    echo "{\"label\":\"$label\",\"sm_mhz\":$sm,\"r\":$line}" >>"$OUT/results.jsonl"
    echo "$label: sm_mhz $sm $line" | cut -c1-300
}

M5="menger:5 --frames 30"
# stress TIMEOUT: the numerical stress suite on the Vulkan casters, host
# and device recast lists; its rows to $OUT/stress*.jsonl, one line each.
stress() {
    local limit=$1 how
    for how in host on-device; do
        if [ -n "${BUDGET:-}" ] && [ $((SECONDS + limit)) -gt "$BUDGET" ]; then
            echo "stress $how: skipped: BUDGET"
            continue
        fi
        local extra=()
        if [ $how = on-device ]; then extra=(--on-device); fi
        timeout "$limit" "${X}" stress --caster vk-single,vk-cell,vk-packet "${extra[@]}" --json \
            >"$OUT/stress-$how.jsonl" 2>>"$OUT/stderr.log"
        echo "stress $how: rc $? $(tail -1 "$OUT/stress-$how.jsonl" | cut -c1-200)"
        grep '"ok":false' "$OUT/stress-$how.jsonl" | head -5
    done
}
# A/B: earlier binaries (.gpu/xtask-base, optionally .gpu/xtask-mid)
# against this one, interleaved, same machine.
ab() {
    if [ -x .gpu/xtask-base ]; then
        # One round in quick mode (a short lease, after the numbers that
        # matter most), two otherwise.
        ROUNDS=2
        if [ "${1:-}" = quick ]; then ROUNDS=1; fi
        for round in $(seq $ROUNDS); do
            for p in f32 f64; do
                for b in base mid; do
                    if [ -x .gpu/xtask-$b ]; then
                        X=.gpu/xtask-$b run "$b vk-single $p ($round)" 60 $M5 --caster vk-single --precision $p
                    fi
                done
                run "new 100^3 vk-single $p ($round)" 60 $M5 --caster vk-single --precision $p --grid 100,100,100
                run "new vk-single $p ($round)" 60 $M5 --caster vk-single --precision $p
            done
        done
    fi
}
NGPU=$(nvidia-smi -L 2>/dev/null | wc -l)
if [ "${NGPU:-0}" -ge 2 ]; then
    # Several GPUs (the multi-GPU issue): sort-first on all of them.
    run "vk-single f32 menger:6 x1" 120 menger:6 --frames 20 --caster vk-single
    run "vk-single f32 menger:6 all GPUs" 120 menger:6 --frames 20 --caster vk-single --devices all
    run "vk-single f32 menger:5 all GPUs" 60 $M5 --caster vk-single --devices all
fi
if [ "${1:-}" = close ]; then
    # The open targets' numbers only, the most wanted first (a call cut
    # short keeps what results.jsonl holds): the whole replay (#8: >= 1000
    # volumes/s; 913 with the scatter in the thirteenth session's call 3,
    # before the last two preparation cuts), the scatter against copies on
    # the last 300 twice, interleaved (415 against 836 in one call), the
    # joined walk's step at 8 parts (#8: 1/8 <= 3x; 0.69 ms at 4 parts,
    # 3.67 at 8, same pipeline and work) with dedicated allocations where
    # .gpu/xtask-exp is carried, the adaptive ratio (#10: <= 1.3x; 1.36x
    # on the H100) over the recast's spread.
    run "vk-single f32 animate 1 all no read-back" 80 menger:5 --caster vk-single --animate 1 --no-readback
    for round in 1 2; do
        run "replay scatter $round" 40 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
        run "replay copies $round" 40 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback --set scatter=off
    done
    run "vk-single f32 on device" 30 $M5 --caster vk-single --no-readback --reference exact
    run "vk-single adaptive on device" 30 $M5 --caster vk-single --precision adaptive --no-readback --reference exact
    for sp in 8 4; do
        run "adaptive spread $sp" 30 $M5 --caster vk-single --precision adaptive --no-readback --set list-spread=$sp
    done
    run "joined 1/2 on device" 30 $M5 --caster vk-single --memory-budget 196000000 --no-readback
    run "joined out-of-core 1/8 on device" 30 $M5 --caster vk-single --memory-budget 49000000 --no-readback --reference exact
    run "pass-by-pass 1/4" 30 $M5 --caster vk-single --memory-budget 98000000 --no-readback --set joined=off
    if [ -x .gpu/xtask-exp ]; then
        SUBCAST_DEDICATED=1 X=.gpu/xtask-exp run "dedicated joined 1/4" 30 $M5 --caster vk-single --memory-budget 98000000 --no-readback
    fi
    # The joined walk's part loop flattened (one step an iteration), where
    # the experiment binary is carried.
    if [ -x .gpu/xtask-exp2 ]; then
        X=.gpu/xtask-exp2 run "flat-loop joined 1/4" 30 $M5 --caster vk-single --memory-budget 98000000 --no-readback
    fi
    run "menger-flush:5 adaptive on device" 30 menger-flush:5 --frames 30 --caster vk-single --precision adaptive --no-readback --reference exact
    run "vk-single f64 on device" 30 $M5 --caster vk-single --precision f64 --no-readback --reference exact
    run "cpu-single f32" 30 menger:5 --frames 5 --caster cpu-single --threads "$THREADS"
    run "vk-single f32 menger:6 on device" 60 menger:6 --frames 30 --caster vk-single --no-readback
    run "vk-single f32 3840x2160 on device" 30 menger:5 --frames 30 --size 3840x2160 --caster vk-single --no-readback
    SKIP_FULL=1
fi
if [ "${1:-}" = short ]; then
    # The shortest call, what decides the issues first: #8's out-of-core
    # 1/8 and replay (its last 300, then the whole job), #10's adaptive
    # ratio with the automatic and the watertight triangle test, then
    # menger-flush:5 both ways, the stress suite on the card, and the
    # comparisons: the replay one batch after the other (.gpu/xtask-exp2),
    # 7ca64d9's walk over parts, the clocked build.
    run "vk-single f32 on device" 20 $M5 --caster vk-single --no-readback --reference exact
    run "joined 1/8 exact" 25 $M5 --caster vk-single --memory-budget 49000000 --no-readback --reference exact
    run "replay last 300" 25 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
    run "vk-single adaptive on device" 20 $M5 --caster vk-single --precision adaptive --no-readback --reference exact
    run "adaptive watertight" 20 $M5 --caster vk-single --precision adaptive --no-readback --reference exact --set triangle-test=watertight
    run "vk-single f32 (2)" 20 $M5 --caster vk-single --no-readback
    run "vk-single adaptive (2)" 20 $M5 --caster vk-single --precision adaptive --no-readback
    run "vk-single f32 animate 1 all no read-back" 45 menger:5 --caster vk-single --animate 1 --no-readback
    run "menger-flush:5 adaptive" 20 menger-flush:5 --frames 30 --caster vk-single --precision adaptive --no-readback --reference exact
    run "menger-flush:5 adaptive watertight" 20 menger-flush:5 --frames 30 --caster vk-single --precision adaptive --no-readback --reference exact --set triangle-test=watertight
    stress 40
    if [ -x .gpu/xtask-exp2 ]; then
        X=.gpu/xtask-exp2 run "serial replay last 300" 25 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
    fi
    if [ -x .gpu/xtask-old ]; then
        X=.gpu/xtask-old run "old joined 1/8" 20 $M5 --caster vk-single --memory-budget 49000000 --no-readback
    fi
    run "clock joined 1/8" 20 menger:5 --frames 3 --caster vk-single --memory-budget 49000000 --no-readback --stats
    run "clock in core" 20 menger:5 --frames 3 --caster vk-single --no-readback --stats
    if [ -x .gpu/xtask-exp2 ]; then
        X=.gpu/xtask-exp2 run "flat-loop joined 1/8" 20 $M5 --caster vk-single --memory-budget 49000000 --no-readback
    fi
    SKIP_FULL=1
fi
if [ "${1:-}" = confirm ]; then
    # The sixteenth session's last call: a build with its build script run
    # afresh (the calls before carried one whose variant table lacked the
    # clocked build), #10's ratio, #8's parts and replay, the clock.
    run "vk-single f32 on device" 20 $M5 --caster vk-single --no-readback --reference exact
    run "vk-single adaptive on device" 20 $M5 --caster vk-single --precision adaptive --no-readback --reference exact
    run "vk-single adaptive (2)" 20 $M5 --caster vk-single --precision adaptive --no-readback
    run "vk-single f32 (2)" 20 $M5 --caster vk-single --no-readback
    run "joined 1/8 exact" 25 $M5 --caster vk-single --memory-budget 49000000 --no-readback --reference exact
    run "clock in core" 20 menger:5 --frames 3 --caster vk-single --no-readback --stats
    run "clock joined 1/8" 20 menger:5 --frames 3 --caster vk-single --memory-budget 49000000 --no-readback --stats
    run "replay last 300" 25 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
    run "whole replay" 45 menger:5 --caster vk-single --animate 1 --no-readback
    SKIP_FULL=1
fi
if [ "${1:-}" = secondary ]; then
    # The seventeenth session's last call: the secondary rays' order
    # checked against the crossings' error bounds (.gpu/xtask) against the
    # build before (.gpu/xtask-prev), interleaved: f32 and adaptive on
    # menger:5 and menger-flush:5 (more code in every cell step: occupancy),
    # vk-cell adaptive; then the stress suite, now exact for every
    # caster's adaptive frame.
    for round in 1 2; do
        run "f32 ($round)" 20 $M5 --caster vk-single --no-readback
        X=.gpu/xtask-prev run "prev f32 ($round)" 20 $M5 --caster vk-single --no-readback
        run "adaptive ($round)" 20 $M5 --caster vk-single --precision adaptive --no-readback --reference exact
        X=.gpu/xtask-prev run "prev adaptive ($round)" 20 $M5 --caster vk-single --precision adaptive --no-readback --reference exact
    done
    run "flush adaptive" 25 menger-flush:5 --frames 30 --caster vk-single --precision adaptive --no-readback --reference exact
    X=.gpu/xtask-prev run "prev flush adaptive" 25 menger-flush:5 --frames 30 --caster vk-single --precision adaptive --no-readback --reference exact
    run "vk-cell adaptive" 25 $M5 --caster vk-cell --precision adaptive --no-readback --reference exact
    X=.gpu/xtask-prev run "prev vk-cell adaptive" 25 $M5 --caster vk-cell --precision adaptive --no-readback --reference exact
    stress 40
    SKIP_FULL=1
fi
if [ "${1:-}" = again ]; then
    # The seventeenth session's second call: the whole replay, which
    # varied most between the sixteenth session's machines (566-986
    # volumes/s), again on one machine; the adaptive frame once more.
    for round in 1 2 3; do
        run "whole replay ($round)" 45 menger:5 --caster vk-single --animate 1 --no-readback
    done
    run "vk-single f32" 20 $M5 --caster vk-single --no-readback
    run "vk-single adaptive" 20 $M5 --caster vk-single --precision adaptive --no-readback
    SKIP_FULL=1
fi
if [ "${1:-}" = ahead ]; then
    # The sixteenth session's second call: the replay of one build
    # (.gpu/xtask; then: bench/gpu/points-ahead.patch, the reference
    # points computed ahead on the classification thread, not kept)
    # against another (.gpu/xtask-prev), the whole job and its last 300,
    # interleaved; #10's adaptive frame again (the first one of the call
    # before took 3.3 ms against 0.65 in the same call).
    run "vk-single f32 on device" 20 $M5 --caster vk-single --no-readback --reference exact
    run "vk-single adaptive on device" 20 $M5 --caster vk-single --precision adaptive --no-readback --reference exact
    run "vk-single adaptive on device (2)" 20 $M5 --caster vk-single --precision adaptive --no-readback --reference exact
    run "vk-single f32 (2)" 20 $M5 --caster vk-single --no-readback
    run "vk-single adaptive (3)" 20 $M5 --caster vk-single --precision adaptive --no-readback
    for round in 1 2; do
        run "whole replay ($round)" 45 menger:5 --caster vk-single --animate 1 --no-readback
        if [ -x .gpu/xtask-prev ]; then
            X=.gpu/xtask-prev run "prev whole replay ($round)" 45 menger:5 --caster vk-single --animate 1 --no-readback
        fi
        run "replay last 300 ($round)" 25 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
        if [ -x .gpu/xtask-prev ]; then
            X=.gpu/xtask-prev run "prev replay last 300 ($round)" 25 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
        fi
    done
    SKIP_FULL=1
fi
if [ "${1:-}" = ooc ]; then
    # The shortest call: #8's out-of-core 1/8 with the tree walk against
    # 7ca64d9's, and where the clocked build puts a ray's time.
    run "vk-single f32 on device" 20 $M5 --caster vk-single --no-readback
    run "joined 1/8 exact" 25 $M5 --caster vk-single --memory-budget 49000000 --no-readback --reference exact
    if [ -x .gpu/xtask-old ]; then
        X=.gpu/xtask-old run "old joined 1/8" 20 $M5 --caster vk-single --memory-budget 49000000 --no-readback
    fi
    run "clock joined 1/8" 20 menger:5 --frames 3 --caster vk-single --memory-budget 49000000 --no-readback --stats
    run "clock in core" 20 menger:5 --frames 3 --caster vk-single --no-readback --stats
    run "replay last 300" 25 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
    SKIP_FULL=1
fi
if [ "${1:-}" = step ]; then
    # The fourteenth session's call, the most wanted first (a call cut
    # short keeps what results.jsonl holds): #8's out-of-core 1/8 with the
    # joined walk that follows the split tree (.gpu/xtask) against the
    # walk that tested the parts' boxes (.gpu/xtask-old, 7ca64d9), the
    # clocked build's ticks per ray, #8's whole replay and its last 300 a
    # batch ahead against one after the other (.gpu/xtask-exp2, 29733b1 +
    # flat-loop.patch), #10's adaptive ratio with the automatic triangle
    # test against the watertight one (menger:5 and menger-flush:5), the
    # reference points' threads (SUBCAST_PPT of .gpu/xtask-exp), the
    # recast's spread, then the old walk's step at 8 parts
    # taken apart (cameras along an axis, the split's axes rotated by
    # SUBCAST_SPLIT_SHIFT, dedicated allocations by SUBCAST_DEDICATED).
    run "vk-single f32 on device" 30 $M5 --caster vk-single --no-readback --reference exact
    run "joined 1/8 exact" 30 $M5 --caster vk-single --memory-budget 49000000 --no-readback --reference exact
    if [ -x .gpu/xtask-old ]; then
        X=.gpu/xtask-old run "old joined 1/8" 30 $M5 --caster vk-single --memory-budget 49000000 --no-readback
        X=.gpu/xtask-old run "old f32 in core" 30 $M5 --caster vk-single --no-readback
    fi
    run "clock in core" 30 menger:5 --frames 3 --caster vk-single --no-readback --stats
    run "clock joined 1/8" 30 menger:5 --frames 3 --caster vk-single --memory-budget 49000000 --no-readback --stats
    if [ -x .gpu/xtask-exp2 ]; then
        X=.gpu/xtask-exp2 run "flat-loop joined 1/8" 30 $M5 --caster vk-single --memory-budget 49000000 --no-readback
    fi
    run "vk-single f32 animate 1 all no read-back" 80 menger:5 --caster vk-single --animate 1 --no-readback
    run "replay last 300" 30 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
    if [ -x .gpu/xtask-exp2 ]; then
        # 29733b1's replay: classification and preparation one after the
        # other beside each frame (HEAD: side by side, a batch ahead).
        X=.gpu/xtask-exp2 run "serial replay last 300" 30 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
        run "replay last 300 (2)" 30 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
    fi
    run "vk-single adaptive on device" 30 $M5 --caster vk-single --precision adaptive --no-readback --reference exact
    # The default triangle test (auto: Moller-Trumbore in the adaptive f32
    # pass) against the watertight test throughout, and f32 again.
    run "adaptive watertight" 30 $M5 --caster vk-single --precision adaptive --no-readback --reference exact --set triangle-test=watertight
    run "vk-single f32 (2)" 30 $M5 --caster vk-single --no-readback
    run "vk-single adaptive (2)" 30 $M5 --caster vk-single --precision adaptive --no-readback
    run "menger-flush:5 adaptive" 30 menger-flush:5 --frames 30 --caster vk-single --precision adaptive --no-readback --reference exact
    run "menger-flush:5 adaptive watertight" 30 menger-flush:5 --frames 30 --caster vk-single --precision adaptive --no-readback --reference exact --set triangle-test=watertight
    if [ -x .gpu/xtask-exp ]; then
        SUBCAST_PPT=2048 X=.gpu/xtask-exp run "old replay ppt 2048" 30 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
    fi
    run "adaptive spread 8" 30 $M5 --caster vk-single --precision adaptive --no-readback --set list-spread=8
    for b in 196000000 98000000; do
        run "joined budget $b" 30 $M5 --caster vk-single --memory-budget $b --no-readback
    done
    run "clock joined 1/4" 30 menger:5 --frames 3 --caster vk-single --memory-budget 98000000 --no-readback --stats
    if [ -x .gpu/xtask-exp ]; then
        for ppt in 512 256; do
            SUBCAST_PPT=$ppt X=.gpu/xtask-exp run "old replay ppt $ppt" 40 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
        done
    fi
    run "replay copies" 40 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback --set scatter=off
    run "adaptive spread 4" 30 $M5 --caster vk-single --precision adaptive --no-readback --set list-spread=4
    run "joined 1/8 adaptive exact" 30 $M5 --caster vk-single --precision adaptive --memory-budget 49000000 --no-readback --reference exact
    if [ -x .gpu/xtask-old ]; then
        X=.gpu/xtask-old run "old joined 1/2" 30 $M5 --caster vk-single --memory-budget 196000000 --no-readback
        X=.gpu/xtask-old run "old joined 1/4" 30 $M5 --caster vk-single --memory-budget 98000000 --no-readback
        for eye in 0.3,0.2,4 4,0.3,0.2; do
            X=.gpu/xtask-old run "old eye $eye joined 1/2" 30 $M5 --caster vk-single --memory-budget 196000000 --no-readback --eye $eye
            X=.gpu/xtask-old run "old eye $eye joined 1/4" 30 $M5 --caster vk-single --memory-budget 98000000 --no-readback --eye $eye
            run "eye $eye in core" 30 $M5 --caster vk-single --no-readback --eye $eye
        done
    fi
    if [ -x .gpu/xtask-exp ]; then
        SUBCAST_DEDICATED=1 X=.gpu/xtask-exp run "old dedicated joined 1/4" 30 $M5 --caster vk-single --memory-budget 98000000 --no-readback
        for sh in 1 2; do
            SUBCAST_SPLIT_SHIFT=$sh X=.gpu/xtask-exp run "old split shift $sh joined 1/2" 30 $M5 --caster vk-single --memory-budget 196000000 --no-readback
            SUBCAST_SPLIT_SHIFT=$sh X=.gpu/xtask-exp run "old split shift $sh joined 1/4" 30 $M5 --caster vk-single --memory-budget 98000000 --no-readback
        done
    fi
    run "pass-by-pass 1/4" 30 $M5 --caster vk-single --memory-budget 98000000 --no-readback --set joined=off
    run "vk-single f64 on device" 30 $M5 --caster vk-single --precision f64 --no-readback --reference exact
    run "vk-single f32 again" 30 $M5 --caster vk-single --no-readback
    SKIP_FULL=1
fi
if [ "${1:-}" = joined ]; then
    # Why the joined walk over 16 parts cost 7.1x in core on the H100
    # (3.75 against 0.53 ms; 1.13x on lavapipe, whose "in core" was two
    # parts): the pipelines' registers and spills, the walk over 2, 4, 8
    # and 16 parts, the parts' pointers marked restrict (a build of its
    # own: lavapipe's compiler rejects it), then the replay against the
    # build before (quick free lists, fewer point threads).
    run "vk-single f32 on device" 30 $M5 --caster vk-single --no-readback --pipeline-stats
    run "joined 1/8 on device" 30 $M5 --caster vk-single --memory-budget 49000000 --no-readback --pipeline-stats
    if [ -x .gpu/xtask-restrict ]; then
        X=.gpu/xtask-restrict run "restrict joined 1/8 on device" 30 $M5 --caster vk-single --memory-budget 49000000 --no-readback --pipeline-stats
    fi
    run "vk-single f32 animate 1 no read-back" 60 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
    if [ -x .gpu/xtask-base ]; then
        X=.gpu/xtask-base run "base f32 animate 1 no read-back" 60 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
    fi
    for b in 196000000 98000000 24500000; do
        run "joined 1/$((392000000 / b)) on device" 30 $M5 --caster vk-single --memory-budget $b --no-readback
    done
    run "pass-by-pass 1/2 on device" 30 $M5 --caster vk-single --memory-budget 196000000 --no-readback --set joined=off
    run "vk-single adaptive on device" 30 $M5 --caster vk-single --precision adaptive --no-readback --pipeline-stats
    run "vk-single f32 animate 1 all no read-back" 80 menger:5 --caster vk-single --animate 1 --no-readback
    SKIP_FULL=1
fi
if [ "${1:-}" = scatter ]; then
    # A live update in one scatter dispatch against ~900 copy regions
    # (the replay's frame took 1.1 ms beside 0.53 of cast), then the work
    # of the joined walk counted on the device at 4 and 8 parts (0.69 and
    # 3.67 ms: the same pipeline, so the same code).
    run "replay scatter" 60 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
    run "replay copies" 60 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback --set scatter=off
    run "joined 1/2 stats" 30 menger:5 --frames 5 --caster vk-single --memory-budget 196000000 --no-readback --stats --pipeline-stats
    run "joined 1/4 stats" 30 menger:5 --frames 5 --caster vk-single --memory-budget 98000000 --no-readback --stats --pipeline-stats
    run "in core stats" 30 menger:5 --frames 5 --caster vk-single --no-readback --stats
    for wg in 32x1 16x16; do
        run "joined 1/4 workgroup $wg" 30 $M5 --caster vk-single --memory-budget 98000000 --no-readback --workgroup $wg
    done
    run "replay all scatter" 80 menger:5 --caster vk-single --animate 1 --no-readback
    SKIP_FULL=1
fi
if [ "${1:-}" = parts ]; then
    # The joined walk's step from 4 to 8 parts (0.69 -> 3.67 ms, the same
    # pipeline and the same work counted on the device): dedicated
    # allocations for every device buffer (.gpu/xtask-exp reads
    # SUBCAST_DEDICATED), the pass-by-pass walk at 8 parts; the replay's
    # scatter against copies twice, interleaved (one call gave 415 and 836
    # volumes/s, the whole replay with the scatter 913); the adaptive
    # recast's spread on the H100 (1.36x f32 at 32; the H200 gave 1.26x).
    run "joined 1/4" 30 $M5 --caster vk-single --memory-budget 98000000 --no-readback
    if [ -x .gpu/xtask-exp ]; then
        SUBCAST_DEDICATED=1 X=.gpu/xtask-exp run "dedicated joined 1/4" 30 $M5 --caster vk-single --memory-budget 98000000 --no-readback
    fi
    run "pass-by-pass 1/4" 30 $M5 --caster vk-single --memory-budget 98000000 --no-readback --set joined=off
    for round in 1 2; do
        run "replay copies $round" 40 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback --set scatter=off
        run "replay scatter $round" 40 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
    done
    run "f32 on device" 30 $M5 --caster vk-single --no-readback
    for sp in 32 8 4; do
        run "adaptive spread $sp" 30 $M5 --caster vk-single --precision adaptive --no-readback --set list-spread=$sp
    done
    if [ -x .gpu/xtask-exp ]; then
        SUBCAST_DEDICATED=1 X=.gpu/xtask-exp run "dedicated joined 1/2" 30 $M5 --caster vk-single --memory-budget 196000000 --no-readback
        SUBCAST_DEDICATED=1 X=.gpu/xtask-exp run "dedicated in core" 30 $M5 --caster vk-single --no-readback
    fi
    run "replay all copies" 80 menger:5 --caster vk-single --animate 1 --no-readback --set scatter=off
    SKIP_FULL=1
fi
if [ "${1:-}" = min ]; then
    # A few minutes, for a lease cut short by failed starts: one number for
    # each target still open, the most wanted first (a call cut short
    # keeps what results.jsonl holds).
    run "vk-single adaptive on device" 40 $M5 --caster vk-single --precision adaptive --no-readback --reference exact --pipeline-stats
    run "vk-single f32 on device" 40 $M5 --caster vk-single --no-readback --pipeline-stats
    # A/B against the build before this session's last change (the box
    # structures' comparisons instead of secondary rays), where present.
    if [ -x .gpu/xtask-mid ]; then
        X=.gpu/xtask-mid run "mid vk-single f32 on device" 40 $M5 --caster vk-single --no-readback
        X=.gpu/xtask-mid run "mid vk-single f32 menger:6" 90 menger:6 --frames 30 --caster vk-single --no-readback
        run "vk-single f32 menger:6 on device" 90 menger:6 --frames 30 --caster vk-single --no-readback
    fi
    run "vk-single adaptive recast on device" 40 $M5 --caster vk-single --precision adaptive --no-readback --set adaptive=recast
    run "vk-single adaptive MT on device" 40 $M5 --caster vk-single --precision adaptive --no-readback --triangle-test moller-trumbore --reference exact
    run "vk-single f32 3840x2160 on device" 40 menger:5 --frames 30 --size 3840x2160 --caster vk-single --no-readback
    run "vk-single f32 MT on device" 40 $M5 --caster vk-single --no-readback --triangle-test moller-trumbore --reference exact
    run "vk-single f32 animate 1 no read-back" 60 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
    run "vk-single f32 out-of-core 1/8 on device" 40 $M5 --caster vk-single --memory-budget 49000000 --no-readback
    run "vk-single f32 menger:6 243^3" 90 menger:6 --frames 30 --caster vk-single --grid 243,243,243
    run "vk-single f32 out-of-core 1/8" 40 $M5 --caster vk-single --memory-budget 49000000
    run "vk-single f32 menger:6 MT" 90 menger:6 --frames 30 --caster vk-single --triangle-test moller-trumbore
    run "vk-single adaptive (host lists)" 40 $M5 --caster vk-single --precision adaptive --reference exact
    run "vk-single adaptive recast on device spread 32" 40 $M5 --caster vk-single --precision adaptive --no-readback --set adaptive=recast,list-spread=32
    run "vk-single adaptive recast on device spread 4" 40 $M5 --caster vk-single --precision adaptive --no-readback --set adaptive=recast,list-spread=4
    run "vk-single f32 menger:6" 90 menger:6 --frames 30 --caster vk-single
    run "vk-single f32 animate 1 all no read-back" 60 menger:5 --caster vk-single --animate 1 --no-readback
    SKIP_FULL=1
fi
if [ "${1:-}" = quick ]; then
    # The few numbers a short lease allows, the most wanted first (a lease
    # cut short keeps what results.jsonl holds).
    run "vk-single f32" 60 $M5 --caster vk-single --reference exact
    run "vk-single f64" 60 $M5 --caster vk-single --precision f64 --reference exact
    run "vk-single adaptive" 60 $M5 --caster vk-single --precision adaptive --reference exact
    # The viewer's way: the frame kept on the device, its recast lists
    # made there (frame ms without the read-back).
    run "vk-single f32 on device" 60 $M5 --caster vk-single --no-readback --reference exact --pipeline-stats
    run "vk-single adaptive on device" 60 $M5 --caster vk-single --precision adaptive --no-readback --reference exact --pipeline-stats
    # Against the recast of the uncertain rays in a list pass after the
    # f32 pass (latency-bound: ~3 100 scattered rays), plain and spread
    # over 4 / 32 invocations each (less divergence per subgroup).
    run "vk-single adaptive recast on device" 60 $M5 --caster vk-single --precision adaptive --no-readback --set adaptive=recast
    for sp in 4 32; do
        run "vk-single adaptive recast on device spread $sp" 60 $M5 --caster vk-single --precision adaptive --no-readback --set adaptive=recast,list-spread=$sp
    done
    # A replay's last 300 volumes, one at a time, the host's share of each
    # update overlapped with the frame before (#8: <= 5 ms, >= 1000/s).
    run "vk-single f32 animate 1 no read-back" 90 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
    # 1/8 of menger:5's f32 buffers at the default 201³ (392 MB): a part
    # holds its box's cells only since the seventh session.
    run "vk-single f32 out-of-core 1/8" 60 $M5 --caster vk-single --memory-budget 49000000 --reference exact
    # The parts walked on the device (only counters back per part).
    run "vk-single f32 out-of-core 1/8 on device" 60 $M5 --caster vk-single --memory-budget 49000000 --no-readback --reference exact
    run "vk-single f32 menger:6" 90 menger:6 --frames 30 --caster vk-single
    # menger:6 (2.2 ms at the automatic 203³ against the 2 ms goal): another
    # grid, 243 = 3^5 aligned with the sponge's level-5 walls.
    for g in 243; do
        run "vk-single f32 menger:6 $g^3" 120 menger:6 --frames 30 --caster vk-single --grid $g,$g,$g
    done
    # 4K: the seventh session's run had a median of 10.7 ms but a minimum
    # of 1.94 ms (the steady loop too): kept on the device, and the
    # steady loop, to see which.
    run "vk-single f32 3840x2160 on device" 60 menger:5 --frames 30 --size 3840x2160 --caster vk-single --no-readback
    run "vk-single f32 3840x2160" 60 menger:5 --frames 30 --size 3840x2160 --caster vk-single
    # The ratio to cpu-single, on this machine's CPUs.
    run "cpu-single f32" 60 menger:5 --frames 5 --caster cpu-single --threads "$THREADS"
    run "cpu-single f64" 60 menger:5 --frames 5 --caster cpu-single --precision f64 --threads "$THREADS"
    run "vk-single f32 moller-trumbore" 60 $M5 --caster vk-single --triangle-test moller-trumbore --reference exact
    # The whole job from the stock, volume by volume (#8: volumes per
    # second). drill:10000, random:10000:1, vk-packet and the viewer's
    # presentation (measured in the seventh session) are in the full run.
    run "vk-single f32 animate 1 all no read-back" 90 menger:5 --caster vk-single --animate 1 --no-readback
    SKIP_FULL=1
fi
if [ -z "${SKIP_FULL:-}" ]; then
ab
run "vk-selftest f32" 60 menger:1 --caster vk-selftest
run "vk-selftest f64" 60 menger:1 --caster vk-selftest --precision f64
run "cpu-single f32" 120 menger:5 --frames 5 --caster cpu-single --reference exact --threads "$THREADS"
run "cpu-single f64" 120 menger:5 --frames 5 --caster cpu-single --precision f64 --reference exact --threads "$THREADS"
for c in vk-nearest vk-cell vk-single vk-packet; do
    for p in f32 f64; do
        run "$c $p" 120 $M5 --caster $c --precision $p --reference exact
    done
done
run "vk-single adaptive" 120 $M5 --caster vk-single --precision adaptive --reference exact
run "vk-cell adaptive" 120 $M5 --caster vk-cell --precision adaptive --reference exact
for wg in 16x16; do
    run "vk-packet f32 wg $wg" 120 $M5 --caster vk-packet --workgroup $wg --reference exact
done
run "vk-packet f64 37x29 16x16" 60 menger:3 --size 37x29 --caster vk-packet --workgroup 16x16 --precision f64 --reference exact
for wg in 8x4 16x8 32x4 16x16; do
    run "vk-single f32 wg $wg" 60 $M5 --caster vk-single --workgroup $wg
done
run "vk-single f32 moller-trumbore" 120 $M5 --caster vk-single --triangle-test moller-trumbore --reference exact
run "vk-single f32 out-of-core 1/8" 120 $M5 --caster vk-single --memory-budget 49000000 --reference exact
run "vk-single f32 out-of-core 1/8 on device" 120 $M5 --caster vk-single --memory-budget 49000000 --no-readback --reference exact
# Incremental updates: the last 2000 of menger:5's volumes one at a time,
# a frame after each (the summary line is kept).
run "vk-single f32 animate 1 (last 1000)" 200 menger:5 --caster vk-single --animate 1 --animate-from 13044
run "vk-single f32 animate 1 no read-back" 200 menger:5 --caster vk-single --animate 1 --animate-from 13044 --no-readback
run "vk-single f32 3840x2160" 120 menger:5 --frames 20 --size 3840x2160 --caster vk-single
run "vk-single f32 1920x1080 +present" 120 menger:5 --frames 30 --size 1920x1080 --caster vk-single --present --no-readback
run "vk-single f32 on device" 120 $M5 --caster vk-single --no-readback --reference exact
run "vk-single adaptive on device" 120 $M5 --caster vk-single --precision adaptive --no-readback --reference exact
run "vk-single f32 menger:6" 200 menger:6 --frames 20 --caster vk-single --reference exact --threads "$THREADS"
for s in drill:10000 random:10000:1; do
    run "cpu-single f32 $s" 200 $s --frames 3 --caster cpu-single --threads "$THREADS" --exr "$OUT/ref.exr"
    run "vk-single f32 $s" 200 $s --frames 20 --caster vk-single --reference "$OUT/ref.exr"
done
rm -f "$OUT/ref.exr"
fi

python3 - "$OUT/results.jsonl" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
print()
print(f"{'run':<28} {'cast ms':>9} {'steady':>8} {'frame ms':>9} {'wrong':>7} {'recast':>7} {'hits':>8}")
for row in rows:
    r = row["r"]
    if "error" in r:
        print(f"{row['label']:<28} {r['error']}")
        continue
    f = lambda k, fmt: (fmt % r[k]) if r.get(k) is not None else "-"
    print(f"{row['label']:<28} {f('cast_ms', '%9.3f')} {f('cast_ms_steady', '%8.3f')} {f('frame_ms', '%9.3f')} {f('wrong_pixels', '%7d')} {f('recast_rays', '%7d')} {f('hit_pixels', '%8d')}")
    if row.get("sm_mhz"):
        print(f"{'':<28} SM clock min/median/max through the run: {row['sm_mhz']} MHz")
    if (r.get('parts') or 1) > 1:
        print(f"{'':<28} {r['parts']} parts, joined: {r.get('joined')}")
    if r.get('recast_ms'):
        print(f"{'':<28} of which list passes (recasts, collection) {r['recast_ms']:.3f} ms")
    if r.get('gpu_stats_per_ray') is not None:
        g = r['gpu_stats_per_ray']
        print(f"{'':<28} device counters per ray: {g['cells']:.2f} cells, {g['refs']:.1f} refs, {g['tests']:.1f} tests, {g['secondary_refs']:.1f} secondary refs ({g['rays']} rays)")
        if g.get('clock_ray'):
            print(f"{'':<28} clock ticks per ray: {g['clock_ray']:.0f} (walk {g['clock_walk']:.0f}, part changes {g['clock_parts']:.0f}, cells {g['clock_cells']:.0f})")
    if r.get('recast_in_pass'):
        print(f"{'':<28} of which answered in the f32 pass: {r['recast_in_pass']} rays")
    ps = r.get('pipeline_stats')
    if ps:
        print(f"{'':<28} pipeline: " + ", ".join(f"{k} {v}" for k, v in ps.items())[:300])
    if r.get('present_ms') is not None:
        print(f"{'':<28} viewer presentation (device shading + overlay pass + composite) {r['present_ms']:.3f} ms host")
    if 'volumes_per_s_wall' in r:
        print(f"{'':<28} update {r['update_ms']/max(r['batches'],1):.3f} ms/volume (host preparation {r.get('update_prepare_ms', 0)/max(r['batches'],1):.3f}), classify {r['classify_ms']/max(r['batches'],1):.3f}, cast {r['cast_ms']/max(r['batches'],1):.3f} ms/frame, {r['volumes_per_s_wall']:.0f} volumes/s wall, {r['volumes_per_s_gpu']:.0f} volumes/s update+cast, latency {r.get('latency_ms_per_batch', 0):.3f} ms/volume, frame {r['frame_ms']/max(r['batches'],1):.3f}, host beside it {r.get('host_ms_per_batch') or 0:.3f}")
print(rows[-1]["r"].get("device", "") if rows else "")
PY
