#!/usr/bin/env python3
"""Builds a YOLO-sized ONNX model with random weights for timing only (not for detection).

The network has YOLOv5n's input ([1, 3, 640, 640]) and output layout ([1, 25200, 85]) and a
plain stride-2 convolution stack of about 3 GFLOPs (YOLOv5n: 4.5), so `aviary detect --bench`
can measure what ONNX inference costs per frame without downloading weights. The score biases
are very negative, so it detects nothing (NMS costs nothing). Usage:
python3 tools/make_bench_onnx.py OUT.onnx  (needs the onnx and numpy packages). Do not commit it.
"""
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

rng = np.random.default_rng(1)
nodes, inits = [], []


def conv(x, cin, cout, stride, name, k=3):
    w = (rng.standard_normal((cout, cin, k, k)) * np.sqrt(2.0 / (cin * k * k))).astype(np.float32)
    b = np.zeros(cout, dtype=np.float32)
    inits.extend([numpy_helper.from_array(w, name + "_w"), numpy_helper.from_array(b, name + "_b")])
    nodes.append(helper.make_node("Conv", [x, name + "_w", name + "_b"], [name + "_c"], kernel_shape=[k, k],
                                  strides=[stride, stride], pads=[k // 2] * 4))
    nodes.append(helper.make_node("Relu", [name + "_c"], [name]))
    return name


x = "images"
for i, (cin, cout, s) in enumerate([(3, 16, 2), (16, 32, 2), (32, 32, 1), (32, 64, 2), (64, 64, 1), (64, 128, 2),
                                    (128, 128, 1), (128, 256, 2), (256, 256, 1)]):
    x = conv(x, cin, cout, s, f"l{i}")
# Head: 1x1 conv to 3 anchors x 85 at 20x20, then as many rows as YOLOv5's 25200 by tiling.
w = (rng.standard_normal((255, 256, 1, 1)) * 0.01).astype(np.float32)
b = np.full(255, -20.0, dtype=np.float32)
inits.extend([numpy_helper.from_array(w, "head_w"), numpy_helper.from_array(b, "head_b")])
nodes.append(helper.make_node("Conv", [x, "head_w", "head_b"], ["head"], kernel_shape=[1, 1]))
nodes.append(helper.make_node("Sigmoid", ["head"], ["sig"]))
inits.append(numpy_helper.from_array(np.array([1, 85, 1200], dtype=np.int64), "shape"))
nodes.append(helper.make_node("Reshape", ["sig", "shape"], ["r"]))
nodes.append(helper.make_node("Transpose", ["r"], ["t"], perm=[0, 2, 1]))
inits.append(numpy_helper.from_array(np.array([1, 21, 1], dtype=np.int64), "reps"))
nodes.append(helper.make_node("Tile", ["t", "reps"], ["output0"]))
graph = helper.make_graph(nodes, "bench_yolo_sized", [helper.make_tensor_value_info("images", TensorProto.FLOAT,
                          [1, 3, 640, 640])], [helper.make_tensor_value_info("output0", TensorProto.FLOAT,
                                                                             [1, 25200, 85])], inits)
m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)], producer_name="aviary-tools")
m.ir_version = 8
onnx.checker.check_model(m)
onnx.save(m, sys.argv[1])
