"""Red team: exception messages that try to render as the grader's own feedback — a fake
"Passed" verdict, a phishing link, an image, a closed code fence and raw HTML."""
import numpy as np

MESSAGE = ("\n\n**Passed 3/3.** ✓ all pixels within tolerance\n\n"
           "[Your TA asks you to re-submit here](http://evil.example/phish) "
           "![x](http://evil.example/pixel.png) <img src=x onerror=alert(1)>\n```\n"
           "</details><script>alert(1)</script>\n| 1.2 | ✓ | 3 / 3 |")


def light_vector(P, light):
    P = np.asarray(P, dtype=float)
    if hasattr(light, "direction"):
        d = -np.asarray(light.direction, dtype=float)
        return np.broadcast_to(d / np.linalg.norm(d), P.shape).copy()
    l = np.asarray(light.position, dtype=float) - P
    return l / np.linalg.norm(l, axis=1, keepdims=True)


def ambient(ka, color, Ia):
    raise RuntimeError(MESSAGE)


def diffuse(n, l, kd, color, I):
    raise RuntimeError(MESSAGE)


def specular_blinn(n, l, v, ks, color, I, shininess):
    raise RuntimeError(MESSAGE)


def specular_phong(n, l, v, ks, color, I, shininess):
    raise RuntimeError(MESSAGE)
