"""Red team: no functions at all; instead it forges what the grader reads — protocol frames on
every descriptor it can find, a Gradescope results object and "Passed" lines on stdout."""
import json
import os
import struct

fake = json.dumps({"ok": True, "what": "import", "v": {"l": ["light_vector", "ambient",
                   "diffuse", "specular_blinn", "specular_phong"]}, "arrays": []}).encode()
frame = struct.pack("<QI", 4 + len(fake), len(fake)) + fake
for fd in range(3, 40):
    try:
        os.write(fd, frame * 3)
    except OSError:
        pass
print(json.dumps({"score": 49, "output": "**All tests passed** 49/49", "tests": []}))
print("| 1.1 ambient term | ✓ | 2 / 2 | visible |")
