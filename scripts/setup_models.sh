#!/usr/bin/env bash
# Gets everything hct-onnx needs, in one command, without committing any weights:
#   * ONNX Runtime 1.31.1's shared library from PyPI's onnxruntime wheel;
#   * BlazePose GHUM "full" (npm @mediapipe/pose, Apache-2.0), converted TFLite -> ONNX with
#     tf2onnx and checked against the TFLite model's outputs;
#   * an ONNX model with HRNet-W32's signature, built with the `onnx` package;
#   * a public-domain test photograph (scikit-image's astronaut.png).
# Results are cached in $HCT_MODELS_DIR (default target/models); a Python venv in
# $HCT_PY_VENV (default target/hct-py). Fails loudly on the first error.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${HCT_MODELS_DIR:-$PWD/target/models}
VENV=${HCT_PY_VENV:-$PWD/target/hct-py}
mkdir -p "$OUT"
for tool in python3 npm tar; do
    command -v "$tool" >/dev/null 2>&1 || { echo "error: setup_models.sh needs '$tool'" >&2; exit 1; }
done
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
fi
PY="$VENV/bin/python"
"$PY" -m pip install -q --disable-pip-version-check \
    "onnxruntime==1.31.1" "tf2onnx==1.17.0" "tensorflow-cpu==2.22.0" "onnx==1.23.2" \
    "scikit-image==0.26.0" "numpy<3"
SITE=$("$PY" -c 'import onnxruntime, os; print(os.path.dirname(onnxruntime.__file__))')
cp "$SITE/capi/libonnxruntime.so.1.31.1" "$OUT/"
if [ ! -f "$OUT/pose_landmark_full.tflite" ]; then
    tmp=$(mktemp -d)
    (cd "$tmp" && npm pack --silent "@mediapipe/pose@0.5.1675469404" >/dev/null)
    tar xzf "$tmp"/mediapipe-pose-*.tgz -C "$tmp" package/pose_landmark_full.tflite
    mv "$tmp/package/pose_landmark_full.tflite" "$OUT/"
    rm -rf "$tmp"
fi
if [ ! -f "$OUT/pose_landmark_full.onnx" ]; then
    "$PY" -m tf2onnx.convert --tflite "$OUT/pose_landmark_full.tflite" \
        --output "$OUT/pose_landmark_full.onnx" --opset 17 2>&1 | tail -2
fi
TF_CPP_MIN_LOG_LEVEL=3 "$PY" scripts/verify_blazepose.py "$OUT/pose_landmark_full.tflite" "$OUT/pose_landmark_full.onnx"
"$PY" scripts/make_hrnet_shaped.py "$OUT/hrnet_w32_shaped.onnx"
"$PY" -c 'import skimage, os, shutil, sys; shutil.copy(os.path.join(os.path.dirname(skimage.__file__), "data", "astronaut.png"), sys.argv[1])' "$OUT/astronaut.png"
echo "models ready in $OUT (ONNX Runtime: $OUT/libonnxruntime.so.1.31.1)"
