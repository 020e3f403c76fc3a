"""The lesson server's set-up script (``panel serve app.py --setup explorer/cli/warm.py``, see
``explorer serve``): compiles, or loads from their disk cache, the engine's compiled kernels in
the server process before it takes sessions, so no visitor's first frame waits for them.
Also runnable by hand: ``python -m explorer.cli.warm`` prints what it did."""
from pipeline.engine import warm_up

_done = warm_up()
if __name__ == "__main__":
    print(f"backend {_done['backend']}: ready in {_done['seconds']:.2f} s "
          f"(kernel cache: {_done['cache']})")
