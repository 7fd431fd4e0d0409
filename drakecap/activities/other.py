"""Any other movement: the deepest excursion of the pelvis, no outcomes of its own."""

from __future__ import annotations

from drakecap.activities.base import Activity, ImageMotion


class Other(Activity):
    name = "other"
    detection_order = 100           # what is left

    def detect(self, motion: ImageMotion) -> bool:
        return True


ACTIVITY = Other()
