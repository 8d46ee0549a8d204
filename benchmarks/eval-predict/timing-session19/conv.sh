#!/bin/bash
# one episode at a time, one thread: session 18's search (candle's conv) against the gemm conv
cd /work/main
for M in medium large; do for S in 0 1; do for A in aim-starts aim-gemm; do
  RAYON_NUM_THREADS=1 /work/probes/$A eval --planners predict-coscan --predictor benchmarks/predictor/predictor.safetensors --maps procedural:$M:1 --robots 4 --episodes 1 --seed $S --out /work/probes/tim/$A-$M-$S > /dev/null 2>&1
done; done; done
