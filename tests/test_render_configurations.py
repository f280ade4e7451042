"""The rig-map picture: one panel per configuration, its bones drawn in colour."""
import os

import cv2
import numpy as np

from waldo.assist.cli import main
from waldo.mapping.armature import load_armature

EX = os.path.join(os.path.dirname(__file__), "..", "examples")


def test_drone_picture_has_two_panels_with_coloured_bones(tmp_path, capsys):
    png = tmp_path / "drone.png"
    assert main(["map", os.path.join(EX, "drone.json"), "--elements", "3xlarge,1xmedium,1xultrasonic,hip",
                 "--png", str(png)]) == 0
    img = cv2.imread(str(png))
    assert img is not None and img.shape == (420, 840, 3)          # 2 configurations side by side
    arm = load_armature(os.path.join(EX, "drone.json"))

    def coloured(tile):
        b, g, r = (tile[..., i].astype(int) for i in range(3))
        return (np.abs(r - g) + np.abs(g - b) + np.abs(r - b)) > 60  # not grey / white / black
    left, right = img[:, :420], img[:, 420:]
    # The Head panel: coloured pixels lie along Head's front-view segment (x = 0), none at the arms' tips.
    head, tip = arm["Head"], arm["Arm.L"].tail
    assert coloured(left).sum() > 200
    assert coloured(right).sum() > coloured(left).sum()              # four bones against one
    cols = np.nonzero(coloured(left).any(0))[0]
    assert cols.max() - cols.min() < 150                             # Head alone: a narrow vertical stroke (+ labels)
    assert abs(head.head[0]) < 1e-9 and tip[0] > 1


def test_png_to_a_directory_is_a_clear_error(tmp_path, capsys):
    assert main(["map", os.path.join(EX, "drone.json"), "--png", str(tmp_path)]) == 2
    assert capsys.readouterr().err.startswith("waldo: cannot write")
