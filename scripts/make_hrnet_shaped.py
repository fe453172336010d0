"""Writes an ONNX model with HRNet-W32's signature, 1x3x256x192 -> 1x17x64x48, built with the
`onnx` package: a 4x4 average pool (the heatmap stride) and a fixed 1x1 convolution from 3 to
17 channels followed by a sigmoid. Not a trained network: it proves the NCHW, ImageNet-
normalised path that a user's own HRNet export takes through hct.

usage: python make_hrnet_shaped.py OUT.onnx
"""
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

out = sys.argv[1]
rng = np.random.default_rng(17)
w = rng.normal(0.0, 1.0, size=(17, 3, 1, 1)).astype(np.float32)
b = np.zeros(17, dtype=np.float32)
graph = helper.make_graph(
    [
        helper.make_node("AveragePool", ["image"], ["pooled"], kernel_shape=[4, 4], strides=[4, 4]),
        helper.make_node("Conv", ["pooled", "w", "b"], ["logits"], kernel_shape=[1, 1]),
        helper.make_node("Sigmoid", ["logits"], ["heatmaps"]),
    ],
    "hrnet_w32_shaped",
    [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 256, 192])],
    [helper.make_tensor_value_info("heatmaps", TensorProto.FLOAT, [1, 17, 64, 48])],
    initializer=[numpy_helper.from_array(w, "w"), numpy_helper.from_array(b, "b")],
)
model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
model.ir_version = 8
onnx.checker.check_model(model)
onnx.save(model, out)
print(f"wrote {out}")
