#!/bin/bash
# The GPU benchmark of the Vulkan casters on a machine without Rust: it
# runs the release xtask built elsewhere (.gpu/xtask), checks each run
# against the exact reference where it says so, and prints a table last.
# Every run's JSON line goes to $OUT/results.jsonl.
#
#   bash bench/gpu/run.sh [quick]   vk-single f32 / f64 / adaptive, out-of-core 1/8,
#                                   the replay's last 300 volumes, cpu-single (~2 min)
#   bash bench/gpu/run.sh full      quick, then every vk-* caster and precision, the
#                                   whole replay, menger:6, 4K, drill and random, the
#                                   viewer's presentation (~8 min)
#   bash bench/gpu/run.sh ab        .gpu/xtask-base against .gpu/xtask: menger:5's
#                                   frames compared bitwise, interleaved rounds of
#                                   the quick rows and the whole replay
#   bash bench/gpu/run.sh build     .gpu/xtask-base against .gpu/xtask: menger:5 and
#                                   pocket6k built, and replayed live (~4 min)
#   bash bench/gpu/run.sh jobs      the machining jobs of scenes/jobs: build, vk-single
#                                   f32 / adaptive / f64 against cpu-single f64,
#                                   cpu-packet against cpu-single, a replay (~5 min)
#   bash bench/gpu/run.sh ortho     orthographic views: the jobs' height maps (top view,
#                                   1024 pixels along the stock) on vk-single against
#                                   cpu-single f64, menger:5 from above (~3 min)
#   bash bench/gpu/run.sh watch     watching a job: finish15k against its 1 M-triangle
#                                   design at 1024x768 (scenes/jobs/make_design.py;
#                                   needs python3), pocket6k replayed a volume a frame
#                                   (playback's frames), the viewer's jumps and
#                                   real-time playback under Xvfb (both builds), the
#                                   quick rows of both builds (~7 min)
#   bash bench/gpu/run.sh first     .gpu/xtask-base against .gpu/xtask: the first picture
#                                   (load, classify, flatten, upload, first frame and the
#                                   process's wall time) of menger:5 at 201³ and 100³ and
#                                   of menger:6 and pocket6k, menger:5's frames compared
#                                   bitwise (~4 min)
#   bash bench/gpu/run.sh jumps     pocket6k's playback jumps (render --goto), vk-single
#                                   and cpu-single, each jump's update and frame (~2 min)
#
# The Vulkan loader comes from the .debs in .gl/ (bench/gpu/README.md).
set -u
MODE=${1:-quick}
for f in .gl/*.deb; do dpkg -x "$f" /; done
ldconfig
OUT=${OUT:-/tmp/gpu-out}
mkdir -p "$OUT"
: >"$OUT/results.jsonl"
X=${X:-.gpu/xtask}
nvidia-smi --query-gpu=name,driver_version,clocks.sm,temperature.gpu --format=csv 2>/dev/null | tee "$OUT/gpu.txt"
if ! "$X" devices >"$OUT/devices.txt" 2>&1; then
    export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
    "$X" devices >"$OUT/devices.txt" 2>&1
fi
cat "$OUT/devices.txt"
THREADS=$(nproc)
M5="menger:5 --frames 30"

# run LABEL TIMEOUT ARGS...: one $CMD (render, or heightmap) with binary
# $X, its JSON line tagged with LABEL.
CMD=render
run() {
    local label=$1 limit=$2
    shift 2
    local line t0 wall
    t0=$(date +%s%N)
    line=$(timeout "$limit" "$X" $CMD "$@" --json 2>>"$OUT/stderr.log" | tail -1)
    wall=$((($(date +%s%N) - t0) / 1000000))
    if [ -z "$line" ]; then line='{"error":"failed or timed out"}'; fi
    echo "{\"label\":\"$label\",\"wall_ms\":$wall,\"r\":$line}" >>"$OUT/results.jsonl"
    echo "$label: $line" | cut -c1-200
}

# The rows every mode times: the answers checked against the exact sponge.
quick_rows() {
    local tag=$1
    run "$tag f32" 60 $M5 --caster vk-single --no-readback --reference exact
    run "$tag adaptive" 60 $M5 --caster vk-single --precision adaptive --no-readback --reference exact
    run "$tag f64" 60 $M5 --caster vk-single --precision f64 --no-readback --reference exact
    run "$tag out-of-core 1/8" 60 $M5 --caster vk-single --memory-budget 49000000 --no-readback --reference exact
}

case $MODE in
quick | full)
    quick_rows vk-single
    run "replay last 300" 90 menger:5 --caster vk-single --animate 1 --animate-from 13744 --no-readback
    run "cpu-single f32" 60 menger:5 --frames 5 --caster cpu-single --threads "$THREADS"
    ;;
ab | first)
    # The two builds' frames, bitwise: the hit buffers as EXR files.
    for p in f32 adaptive f64 ooc; do
        args="--precision $p"
        if [ $p = ooc ]; then args="--memory-budget 49000000"; fi
        for b in base new; do
            X=.gpu/xtask
            if [ $b = base ]; then X=.gpu/xtask-base; fi
            "$X" render menger:5 --caster vk-single $args --exr "$OUT/$b-$p.exr" >/dev/null 2>>"$OUT/stderr.log"
        done
        if cmp -s "$OUT/base-$p.exr" "$OUT/new-$p.exr"; then same=true; else same=false; fi
        echo "{\"label\":\"frames $p bitwise equal\",\"r\":{\"same\":$same}}" >>"$OUT/results.jsonl"
        echo "frames $p: bitwise equal $same"
        rm -f "$OUT/base-$p.exr" "$OUT/new-$p.exr"
    done
    for round in 1 2; do
        for b in base new; do
            X=.gpu/xtask
            if [ $b = base ]; then X=.gpu/xtask-base; fi
            if [ "$MODE" = first ]; then
                run "$b ($round) menger:5 first" 60 menger:5 --caster vk-single --no-readback
                run "$b ($round) menger:5 100³ first" 60 menger:5 --grid 100,100,100 --caster vk-single --no-readback
                run "$b ($round) menger:6 first" 120 menger:6 --caster vk-single --no-readback
                run "$b ($round) pocket6k first" 90 --gcode scenes/jobs/pocket6k.nc --tools scenes/jobs/tools.toml --caster vk-single --no-readback
                run "$b ($round) f32" 60 $M5 --caster vk-single --no-readback --reference exact
            else
                quick_rows "$b ($round)"
                run "$b ($round) whole replay" 90 menger:5 --caster vk-single --animate 1 --no-readback
            fi
        done
    done
    ;;
build)
    # The host's build and the live replay, .gpu/xtask-base against
    # .gpu/xtask, interleaved: classification and flattening of menger:5
    # and pocket6k, and their replays.
    J="--gcode scenes/jobs/pocket6k.nc --tools scenes/jobs/tools.toml"
    for round in 1 2; do
        for b in base new; do
            X=.gpu/xtask
            if [ $b = base ]; then X=.gpu/xtask-base; fi
            run "$b ($round) menger:5 build" 60 menger:5 --frames 5 --caster vk-single --no-readback
            run "$b ($round) menger:5 whole replay" 90 menger:5 --caster vk-single --animate 1 --no-readback
            run "$b ($round) pocket6k build" 90 $J --frames 5 --caster vk-single --no-readback
            run "$b ($round) pocket6k replay 100" 150 $J --caster vk-single --animate 100 --no-readback
        done
    done
    ;;
jobs)
    T=scenes/jobs/tools.toml
    for j in pocket6k finish15k; do
        J="--gcode scenes/jobs/$j.nc --tools $T"
        run "$j cpu-single f64 (reference)" 120 $J --frames 3 --caster cpu-single --precision f64 --threads "$THREADS" --exr "$OUT/ref.exr"
        run "$j cpu-single f32" 120 $J --frames 5 --caster cpu-single --threads "$THREADS" --reference "$OUT/ref.exr"
        run "$j cpu-packet f32" 120 $J --frames 5 --caster cpu-packet --threads "$THREADS" --reference "$OUT/ref.exr"
        run "$j vk-single f32" 120 $J --frames 30 --caster vk-single --no-readback --reference "$OUT/ref.exr"
        run "$j vk-single adaptive" 120 $J --frames 30 --caster vk-single --precision adaptive --no-readback --reference "$OUT/ref.exr"
        run "$j vk-single f64" 120 $J --frames 30 --caster vk-single --precision f64 --no-readback --reference "$OUT/ref.exr"
        run "$j replay, 100 volumes a frame" 150 $J --caster vk-single --animate 100 --no-readback
    done
    rm -f "$OUT/ref.exr"
    ;;
ortho)
    run "menger:5 from above, f32" 60 $M5 --ortho 2.6 --eye 0.3,0.2,4 --target 0,0,0 --caster vk-single --no-readback --reference exact
    run "menger:5 from above, adaptive" 60 $M5 --ortho 2.6 --eye 0.3,0.2,4 --target 0,0,0 --caster vk-single --precision adaptive --no-readback --reference exact
    CMD=heightmap
    T=scenes/jobs/tools.toml
    for j in pocket6k finish15k; do
        J="--gcode scenes/jobs/$j.nc --tools $T"
        run "$j height map cpu-single f64 (ref.)" 180 $J --frames 3 --caster cpu-single --precision f64 --threads "$THREADS" --hits "$OUT/ref.exr"
        run "$j height map vk-single f32" 150 $J --frames 30 --caster vk-single --no-readback --reference "$OUT/ref.exr" --png "$OUT/$j-height.png" --truth 4
        run "$j height map vk-single adaptive" 120 $J --frames 30 --caster vk-single --precision adaptive --no-readback --reference "$OUT/ref.exr"
        run "$j height map vk-single f64" 150 $J --frames 30 --caster vk-single --precision f64 --no-readback --truth 4
    done
    CMD=render
    rm -f "$OUT/ref.exr"
    ;;
watch)
    D=/tmp/finish15k-design.stl
    if python3 scenes/jobs/make_design.py "$D" >>"$OUT/stderr.log" 2>&1; then
        F=bench/scenes/finish15k.toml
        run "finish15k design, checked" 300 $F --size 1024x768 --caster vk-single --design "$D" --design-check 2000 --threads "$THREADS"
        run "finish15k design" 300 $F --size 1024x768 --caster vk-single --design "$D" --threads "$THREADS"
        rm -f "$D"
    else
        echo '{"label":"finish15k design","r":{"error":"no python3 to write the design"}}' >>"$OUT/results.jsonl"
    fi
    J="--gcode scenes/jobs/pocket6k.nc --tools scenes/jobs/tools.toml"
    run "pocket6k 1 a frame, 1280x800" 300 $J --size 1280x800 --caster vk-single --animate 1 --animate-from 20000 --no-readback
    # The viewer under Xvfb where there is one: jumps along pocket6k (each
    # followed by two frames: bench's max is the first, with the update),
    # then real-time playback; both builds.
    if command -v Xvfb >/dev/null; then
        Xvfb :55 -screen 0 1400x900x24 -nolisten tcp >/dev/null 2>&1 &
        XP=$!
        sleep 2
        for b in base new; do
            X=.gpu/xtask
            if [ $b = base ]; then X=.gpu/xtask-base; fi
            # The job is built first: the commands wait for it.
            {
                sleep 25
                for c in "tool off" "bench 5" "step -1" "bench 2" "step -10" "bench 2" \
                    "goto 5990" "bench 2" "goto 3000" "bench 2" "step -1" "bench 2" \
                    "goto 1000" "bench 2" "goto 6000" "bench 2" "goto 100" "bench 2" \
                    "goto end" "bench 2" "goto 2000" "speed real" "play" "bench 300"; do
                    echo "$c"
                    sleep 1.5
                done
                sleep 8
                echo quit
            } | DISPLAY=:55 timeout 200 "$X" view bench/scenes/pocket6k.toml --size 1280x800 >"$OUT/view-$b.txt" 2>&1
            echo "viewer ($b):"
            grep -E "^at line|^bench|^viewer:|rror" "$OUT/view-$b.txt" | cut -c1-260
        done
        kill $XP
    else
        echo "no Xvfb here: the viewer's jumps are not measured"
    fi
    for b in base new; do
        X=.gpu/xtask
        if [ $b = base ]; then X=.gpu/xtask-base; fi
        quick_rows "$b"
    done
    ;;
jumps)
    # A playback's jumps along pocket6k (render --goto: the viewer's
    # World), vk-single at 1280x800 and cpu-single at 640x480, each jump's
    # line printed.
    J="--gcode scenes/jobs/pocket6k.nc --tools scenes/jobs/tools.toml"
    L=6469,6459,5990,3000,2999,3000,1000,6000,100,end,50%,5%
    for c in "vk-single --size 1280x800" "cpu-single --size 640x480 --threads $THREADS"; do
        timeout 300 "$X" render $J --caster $c --goto $L --json >"$OUT/jumps.jsonl" 2>>"$OUT/stderr.log"
        echo "jumps, $c:"
        cat "$OUT/jumps.jsonl"
        tail -1 "$OUT/jumps.jsonl" | sed "s/^/{\"label\":\"jumps $c\",\"r\":/; s/\$/}/" >>"$OUT/results.jsonl"
    done
    ;;
*)
    echo "unknown mode $MODE (quick, full, ab, first, build, jobs, ortho, watch, jumps)"
    exit 2
    ;;
esac
if [ "$MODE" = full ]; then
    for c in vk-nearest vk-cell vk-packet; do
        for p in f32 f64; do
            run "$c $p" 120 $M5 --caster $c --precision $p --reference exact
        done
    done
    run "vk-cell adaptive" 120 $M5 --caster vk-cell --precision adaptive --reference exact
    run "whole replay" 120 menger:5 --caster vk-single --animate 1 --no-readback
    run "menger:6" 200 menger:6 --frames 20 --caster vk-single --no-readback --reference exact
    run "3840x2160" 60 menger:5 --frames 30 --size 3840x2160 --caster vk-single --no-readback
    run "1920x1080 +present" 60 menger:5 --frames 30 --size 1920x1080 --caster vk-single --present --no-readback
    for s in drill:10000 random:10000:1; do
        run "cpu-single $s" 200 $s --frames 3 --caster cpu-single --threads "$THREADS" --exr "$OUT/ref.exr"
        run "vk-single $s" 200 $s --frames 20 --caster vk-single --reference "$OUT/ref.exr"
    done
    rm -f "$OUT/ref.exr"
fi

python3 - "$OUT/results.jsonl" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
print()
print(f"{'run':<34} {'cast ms':>9} {'min':>8} {'wrong':>6} {'recast':>7} {'volumes/s':>10} {'ms/volume':>10} {'build ms':>9} {'classify':>8} {'flatten':>8} {'upload':>7}")
for row in rows:
    r = row["r"]
    if "error" in r:
        print(f"{row['label']:<34} {r['error']}")
        continue
    if "same" in r:
        print(f"{row['label']:<34} {'yes' if r['same'] else 'NO'}")
        continue
    f = lambda k, fmt: (fmt % r[k]) if r.get(k) is not None else "-"
    vps = f('volumes_per_s_wall', '%10.0f')
    lat = f('latency_ms_per_batch', '%10.3f')
    cast = r.get('cast_ms')
    if 'volumes_per_s_wall' in r and r.get('batches'):
        cast = r['cast_ms'] / r['batches']
    build = (r.get('load_ms') or 0) + (r.get('build_ms') or 0)
    print(f"{row['label']:<34} {cast if cast is not None else float('nan'):9.3f} {f('cast_ms_min', '%8.3f')} {f('wrong_pixels', '%6d')} {f('recast_rays', '%7d')} {vps:>10} {lat:>10} {build:9.0f} {f('classify_ms', '%8.0f')} {f('flatten_ms', '%8.0f')} {f('upload_ms', '%7.0f')}")
for row in rows:
    r = row["r"]
    if r.get("batch_size") == 1 and r.get("batches"):
        n = r["batches"]
        print(f"{row['label']:<34} a frame: classify {r['classify_ms']/n:.2f} + update {r['update_ms']/n:.2f} + cast {r['cast_ms']/n:.2f} ms, {r['volumes_per_s_wall']:.0f} volumes/s")
    d = r.get("deviation")
    if d:
        c = d.get("check")
        chk = f", {c['equal']}/{c['pixels']} equal to the brute force" if c else ""
        g, e = d.get("gouge") or {}, d.get("excess") or {}
        print(f"{row['label']:<34} deviation {d['ms']:.1f} ms ({d['threads']} threads, {d['triangles']} triangles, tree {d['tree_ms']:.0f} ms, load {d['load_ms']:.0f} ms){chk}; gouge {g.get('distance', 0):.4f}, excess {e.get('distance', 0):.4f}")
first = [row for row in rows if row["label"].endswith(" first")]
if first:
    print()
    print(f"{'first picture':<34} {'load':>6} {'classify':>8} {'(stock)':>7} {'flatten':>8} {'upload':>7} {'frame':>7} {'sum ms':>7} {'open':>5} {'picture':>8} {'process':>8} {'peak GiB':>8}")
for row in first:
    r = row["r"]
    if "error" in r:
        continue
    parts = [r.get(k) or 0 for k in ("load_ms", "classify_ms", "flatten_ms", "upload_ms", "frame_ms")]
    rss = (r.get("peak_rss_bytes") or 0) / 2**30
    stock = f"{r['stock_ms']:7.0f}" if r.get("stock_ms") is not None else f"{'-':>7}"
    picture = f"{r['picture_ms']:8.0f}" if r.get("picture_ms") is not None else f"{'-':>8}"
    warm = f"{r['open_ms']:.0f}" if r.get("open_ms") is not None else "-"
    print(f"{row['label']:<34} {parts[0]:6.0f} {parts[1]:8.0f} {stock} {parts[2]:8.0f} {parts[3]:7.0f} {parts[4]:7.2f} {sum(parts):7.0f} {warm:>5} {picture} {row['wall_ms']:8d} {rss:8.2f}")
for row in rows:
    t = row["r"].get("truth")
    if t:
        print(f"{row['label']:<34} against the envelope: {t['wrong']} wrong of {t['compared']} (every {t['stride']}th, {t['near_walls']} near walls), max error {t['max_error_mm']:.4f} mm")
if rows:
    print(rows[-1]["r"].get("device", ""))
PY
