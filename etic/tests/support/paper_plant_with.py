"""The paper's plant of examples/python/plant.py with the first entry of its matrix B set to a
value of the caller's, whatever system the run declares: a plant of the user's own that runs the
declared system (B11 = 1.25, the paper's) or another one, for the tests of the trigger's drift
check. It also takes a run that declares the paper's example as formulas
(examples/paper-formula.toml) as the paper's, which plant.py itself refuses as another model.

    python3 paper_plant_with.py B11 [plant.py's flags]
"""

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../../examples/python"))
import etic_wire as w  # noqa: E402
import plant  # noqa: E402

plant.B = plant.B.copy()
plant.B[0, 0] = float(sys.argv.pop(1))
read_card = w.load_card


def load_card_as_paper(path: str) -> dict:
    card = read_card(path)
    if card["plant"]["model"] == "formula":
        card["plant"]["model"] = "paper-example"
    return card


w.load_card = load_card_as_paper
sys.exit(plant.main())
