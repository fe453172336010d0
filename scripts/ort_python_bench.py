"""Times Python onnxruntime on a model and a raw float32 input tensor (one intra-op thread,
like hct-onnx): prints the median milliseconds of `runs` calls to InferenceSession.run.

usage: python ort_python_bench.py MODEL.onnx INPUT_NAME INPUT.f32 SHAPE(comma) RUNS
"""
import sys
import time

import numpy as np
import onnxruntime as ort

model, name, raw, shape, runs = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], int(sys.argv[5])
x = np.fromfile(raw, dtype=np.float32).reshape([int(s) for s in shape.split(",")])
opts = ort.SessionOptions()
opts.intra_op_num_threads = 1
opts.inter_op_num_threads = 1
s = ort.InferenceSession(model, opts, providers=["CPUExecutionProvider"])
for _ in range(5):
    s.run(None, {name: x})
times = []
for _ in range(runs):
    t = time.perf_counter()
    s.run(None, {name: x})
    times.append((time.perf_counter() - t) * 1e3)
print(f"{np.median(times):.4f}")
