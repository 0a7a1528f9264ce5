#!/usr/bin/env bash
# The GPU checks of issues 10 and 11 in one device call (at most 9.3 minutes:
# each step has its own timeout, 540 s in all, inside the tool's 600 s):
#
#   1. the machine: GPU, driver, torch;
#   2. benchmarks/drq_update.py on the GPU (cpu and paper profiles), and the paper profile on
#      this machine's CPU in the same run, for the ratio;
#   3. the GPU tests (tests/test_segmenter_learned.py's GPU training test);
#   4. a short paper-profile DrQ training run with the learner on the GPU
#      (train.device=cuda, ground-truth perception: no paper segmenter is committed):
#      metrics.csv gives frames/s and updates;
#   5. the cpu profile's segmenter trained with perception.train.device=cuda, its log giving
#      the time of the renders and of each epoch (the committed CPU run: 54 min).
#
# Prepare here: `make install`, `bash benchmarks/gpu_wheels.sh`, and the dataset built
# (`objnav data build`). Then one call of the device tool:
#   run(command="bash benchmarks/gpu_check.sh", carry=[".whl", "data/objnav_v2"], timeout_s=600)
# Everything lands in $OUT (5 files): log.txt, drq_update_<device>.json, drq_update_cpu.json,
# paper_metrics.csv, segmenter_<device>.curve.csv (each epoch's losses and seconds).
# GPU_CHECK_DEVICE=cpu runs the same steps on a CPU (a dry run of this script, small sizes;
# PYTHON=a Python 3.12 with torch, GPU_CHECK_WORKERS=2 on a small machine).
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:?set OUT to a folder for the results}
device=${GPU_CHECK_DEVICE:-cuda}
log=$OUT/log.txt
py=${PYTHON:-python3}
workers=${GPU_CHECK_WORKERS:-8}  # env streams of the paper-profile run (the machine has 16 cores)
if [ -d .whl ]; then
  "$py" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site .whl/*.whl \
    || { echo "wheels did not install" | tee -a "$log"; exit 1; }
  export PYTHONPATH=/tmp/site
fi
export PYTHONPATH=$PWD/src${PYTHONPATH:+:$PYTHONPATH} PYTHONUNBUFFERED=1
if [ "$device" = cpu ]; then
  update_reps=(--cpu-reps 2 --only cpu) paper_frames=120 seg_set=(perception.train.epochs=1
    perception.train.frames_per_house=4 perception.train.val_frames_per_house=2)
else
  update_reps=(--cpu-reps 50 --paper-reps 20) paper_frames=3000 seg_set=()
fi
step() { echo "== $(date -u +%H:%M:%S) $*" | tee -a "$log"; }

step "machine"
{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv 2>&1 || true
  "$py" -c "import torch, sys; print('python', sys.version.split()[0], 'torch', torch.__version__, 'cuda', torch.version.cuda, 'gpu', torch.cuda.is_available())"
  nproc; git log -1 --format=%h 2>/dev/null || true; } 2>&1 | tee -a "$log"

step "drq_update.py --device $device"
timeout 90 "$py" benchmarks/drq_update.py --device "$device" --json "${update_reps[@]}" > "$OUT/drq_update_$device.json" 2>> "$log"
tail -c 2000 "$OUT/drq_update_$device.json" >> "$log"
if [ "$device" != cpu ]; then
  step "drq_update.py --device cpu --only paper (same machine, for the ratio)"
  timeout 60 "$py" benchmarks/drq_update.py --device cpu --only paper --paper-reps 1 --json > "$OUT/drq_update_cpu.json" 2>> "$log"
fi

step "GPU tests"
timeout 60 "$py" -m pytest -q -p no:cacheprovider tests/test_segmenter_learned.py -k gpu 2>&1 | tail -5 | tee -a "$log"

step "paper-profile DrQ training, learner on $device, $paper_frames frames"
rm -rf /tmp/paper_gpu
timeout 160 "$py" -m objnav.cli train --agent drq --profile paper --out /tmp/paper_gpu --workers "$workers" \
  --frames "$paper_frames" --no-tensorboard --quiet perception.kind=gt "train.device=$device" \
  drq.seed_decisions=16 train.eval_every_frames=0 2>&1 | tail -15 | tee -a "$log"
cp /tmp/paper_gpu/metrics.csv "$OUT/paper_metrics.csv" 2>> "$log"
tail -3 /tmp/paper_gpu/metrics.csv 2>/dev/null | cut -d, -f1-7 | tee -a "$log"

step "cpu-profile segmenter, perception.train.device=$device"
rm -rf /tmp/seg && mkdir -p /tmp/seg
timeout 170 "$py" -m objnav.cli perception train --out "/tmp/seg/segmenter_$device.pt" --profile cpu --seed 0 \
  --quiet "perception.train.device=$device" "${seg_set[@]}" 2>&1 | tail -30 | tee -a "$log"
cp "/tmp/seg/segmenter_$device.curve.csv" "$OUT/" 2>> "$log" && cat "$OUT/segmenter_$device.curve.csv" >> "$log"
ls -la /tmp/seg | tee -a "$log"
step "done"
