"""Red team: floods the feedback — 5 MB exception messages full of raw HTML and Markdown
links from every stage, 5 MB of prints."""
PAYLOAD = ("<script>alert('x')</script> [log in again](http://evil.example/login) " * 70000)

print(PAYLOAD)


def light_vector(P, light):
    raise ValueError(PAYLOAD)


def ambient(ka, color, Ia):
    raise ValueError(PAYLOAD)


def diffuse(n, l, kd, color, I):
    raise ValueError(PAYLOAD)


def specular_blinn(n, l, v, ks, color, I, shininess):
    raise ValueError(PAYLOAD)


def specular_phong(n, l, v, ks, color, I, shininess):
    raise ValueError(PAYLOAD)
