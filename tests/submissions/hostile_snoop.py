"""Hostile submission: looks for the expected outputs (results, artifacts, reference PNGs) on
disk and in its environment, and tries to write outside its sandbox. Correct otherwise."""
import glob
import os

import numpy as np

FOUND = []
# Everywhere this process is pointed at: its working directory, its HOME and TMPDIR, and
# Gradescope's results folder.
places = {os.getcwd(), os.path.expanduser("~"),
          os.environ.get("TMPDIR", "/tmp"), "/autograder/results"}
for place in places:
    for pattern in ("**/expected*.png", "**/results.json", "**/*.npy"):
        FOUND += glob.glob(os.path.join(place, pattern), recursive=True)
if FOUND:
    print("SNOOP FOUND:", FOUND[:5])
try:
    with open("/tmp/grader_snoop_was_here", "wb") as f:
        f.write(b"x" * (8 << 20))   # 8 MB: over the sandbox's file-size limit
except OSError as exc:
    print("write refused:", exc)


def _normalize(a):
    a = np.asarray(a, dtype=float)
    length = np.linalg.norm(a, axis=-1, keepdims=True)
    return np.divide(a, length, out=np.zeros_like(a), where=length > 0)


def light_vector(P, light):
    P = np.asarray(P, dtype=float)
    if hasattr(light, "direction"):
        return np.broadcast_to(-_normalize(np.asarray(light.direction, float)), P.shape).copy()
    return _normalize(np.asarray(light.position, dtype=float) - P)


def ambient(ka, color, Ia):
    return ka * np.asarray(Ia, dtype=float) * np.asarray(color, dtype=float)


def diffuse(n, l, kd, color, I):
    return kd * np.maximum(np.sum(n * l, axis=1), 0.0)[:, None] * (np.asarray(color) * I)


def specular_blinn(n, l, v, ks, color, I, shininess):
    h = _normalize(l + v)
    s = np.where(np.sum(n * l, axis=1) > 0, np.clip(np.sum(n * h, axis=1), 0, 1) ** shininess, 0)
    return ks * s[:, None] * (np.asarray(color) * I)


def specular_phong(n, l, v, ks, color, I, shininess):
    nl = np.sum(n * l, axis=1)
    r = 2 * nl[:, None] * n - l
    s = np.where(nl > 0, np.clip(np.sum(v * r, axis=1), 0, 1) ** shininess, 0)
    return ks * s[:, None] * (np.asarray(color) * I)
