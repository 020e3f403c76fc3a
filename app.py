"""`panel serve app.py` — the pipeline explorer's lesson app (built in explorer/app/)."""
from explorer.app import create_app

create_app().servable(title="Pipeline explorer")
