"""An honest mistake in the `shading` homework: r = 2(n·l)n + l (the sign of l in the reflection)."""
import numpy as np


def _normalize(a):
    a = np.asarray(a, dtype=float)
    length = np.linalg.norm(a, axis=-1, keepdims=True)
    return np.divide(a, length, out=np.zeros_like(a), where=length > 0)


def light_vector(P, light):
    P = np.asarray(P, dtype=float)
    if hasattr(light, "direction"):
        l = -_normalize(np.asarray(light.direction, dtype=float))
        return np.broadcast_to(l, P.shape).copy()
    return _normalize(np.asarray(light.position, dtype=float) - P)


def ambient(ka, color, Ia):
    return ka * np.asarray(Ia, dtype=float) * np.asarray(color, dtype=float)


def diffuse(n, l, kd, color, I):
    cos = np.maximum(np.sum(n * l, axis=1), 0.0)
    return kd * cos[:, None] * (np.asarray(color) * I)


def _spec(base, nl, ks, color, I, shininess):
    base = np.clip(base, 0.0, 1.0)
    s = np.where(nl > 0, base ** shininess, 0.0)
    return ks * s[:, None] * (np.asarray(color) * I)


def specular_blinn(n, l, v, ks, color, I, shininess):
    h = _normalize(l + v)
    return _spec(np.sum(n * h, axis=1), np.sum(n * l, axis=1), ks, color, I, shininess)


def specular_phong(n, l, v, ks, color, I, shininess):
    nl = np.sum(n * l, axis=1)
    r = 2 * nl[:, None] * n + l
    return _spec(np.sum(v * r, axis=1), nl, ks, color, I, shininess)
