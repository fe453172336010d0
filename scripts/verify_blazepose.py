"""Checks the converted BlazePose ONNX model against the TFLite original on seeded random
inputs: heatmaps and landmarks must agree (max abs difference below 1e-3 and 1e-2 px).

usage: python verify_blazepose.py MODEL.tflite MODEL.onnx
"""
import sys

import numpy as np
import onnxruntime as ort
import tensorflow as tf

tfl_path, onnx_path = sys.argv[1], sys.argv[2]
session = ort.InferenceSession(onnx_path, providers=["CPUExecutionProvider"])
interp = tf.lite.Interpreter(model_path=tfl_path)
interp.allocate_tensors()
inp = interp.get_input_details()[0]
worst = {"heatmap": 0.0, "landmarks": 0.0}
for seed in range(3):
    x = np.random.default_rng(seed).random((1, 256, 256, 3), dtype=np.float32)
    interp.set_tensor(inp["index"], x)
    interp.invoke()
    ref = {tuple(d["shape"]): interp.get_tensor(d["index"]) for d in interp.get_output_details()}
    outs = {o.name: v for o, v in zip(session.get_outputs(), session.run(None, {"input_1": x}))}
    worst["heatmap"] = max(worst["heatmap"], float(np.abs(outs["Identity_3"] - ref[(1, 64, 64, 39)]).max()))
    worst["landmarks"] = max(worst["landmarks"], float(np.abs(outs["Identity"] - ref[(1, 195)]).max()))
print(f"ONNX vs TFLite, 3 random inputs: heatmap max |diff| {worst['heatmap']:.2e}, landmarks {worst['landmarks']:.2e} px")
if worst["heatmap"] > 1e-3 or worst["landmarks"] > 1e-2:
    sys.exit("error: the converted model disagrees with the TFLite model")
