"""A stand-in for a hostile model file, shared by the model-loading tests: an object whose unpickling
writes a marker file, and an SB3 zip copy that carries it."""

import base64
import json
import pickle
import zipfile
from pathlib import Path


class Payload:
    """Unpickling this writes "ran" to ``marker``: the test sees whether a load executed it."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (Path(self.marker).write_text, ("ran",))


def plant(zip_path, out_path, marker):
    """A copy of an SB3 zip whose ``lr_schedule`` unpickles into the payload."""
    with zipfile.ZipFile(zip_path) as src, zipfile.ZipFile(out_path, "w") as dst:
        for item in src.namelist():
            blob = src.read(item)
            if item == "data":
                data = json.loads(blob)
                data["lr_schedule"] = {
                    ":type:": "x",
                    ":serialized:": base64.b64encode(pickle.dumps(Payload(marker))).decode(),
                }
                blob = json.dumps(data).encode()
            dst.writestr(item, blob)
    return out_path
