"""The `genicam` camera node: any GenICam camera (FLIR, Allied Vision, IDS, Basler, ...) through harvesters and
the camera vendor's GenTL producer (a ``.cti`` file that comes with the vendor's SDK, e.g. FLIR's Spinnaker).

Install with ``pip install 'swarmbus[genicam]'`` and name the producer in ``cti`` (or set
``GENICAM_GENTL64_PATH`` as the vendor's installer does).
"""

from __future__ import annotations

import glob
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.plugin import param

from .machine_vision import CameraUnavailable, MachineVisionCamera, MachineVisionParams, feature_settings


@dataclass
class GenICamParams(MachineVisionParams):
    cti: str = param("", "The vendor's GenTL producer (.cti); empty: every producer on GENICAM_GENTL64_PATH")


def producers(cti: str) -> list[str]:
    """The GenTL producer files to load: ``cti`` itself, else every ``.cti`` on ``GENICAM_GENTL64_PATH``."""
    if cti:
        return [cti]
    found: list[str] = []
    for folder in os.environ.get("GENICAM_GENTL64_PATH", "").split(os.pathsep):
        if folder:
            found += sorted(glob.glob(os.path.join(folder, "*.cti")))
    return found


class GenICamCamera(MachineVisionCamera):
    """Publishes frames of any GenICam camera through harvesters and a GenTL producer, stamped by the camera.

    The same parameters and behaviour as ``pylon`` (exposure, gain, frame rate, region of interest, pixel
    format, further features by name, the camera's timestamps, reconnect after an unplug).
    """

    name = "genicam"
    Params = GenICamParams

    def __init__(self, params: GenICamParams, node: Any) -> None:
        super().__init__(params, node)
        try:
            from harvesters.core import Harvester
        except ImportError:
            raise SwarmbusError("the genicam camera plugin needs harvesters: pip install 'swarmbus[genicam]', and "
                                "the camera vendor's GenTL producer (.cti).") from None
        files = producers(params.cti)
        missing = [f for f in files if not Path(f).is_file()]
        if not files or missing:
            raise SwarmbusError(f"node {node.name}: params.cti: no GenTL producer "
                                f"{'at ' + ', '.join(missing) if missing else 'given and none on GENICAM_GENTL64_PATH'}; "
                                f"name the .cti file that came with the camera vendor's SDK.")
        self.harvester = Harvester()
        for f in files:
            self.harvester.add_file(f)
        self.acquirer: Any = None

    def open_device(self) -> str:
        try:
            self.harvester.update()
            devices = list(self.harvester.device_info_list)
            index = next((i for i, d in enumerate(devices)
                          if not self.params.serial or str(d.serial_number) == self.params.serial), None)
            if index is None:
                seen = ", ".join(f"{d.model} {d.serial_number}" for d in devices) or "none"
                raise CameraUnavailable(f"no GenICam camera{' with serial ' + self.params.serial if self.params.serial else ''} "
                                        f"found through {', '.join(producers(self.params.cti))} (seen: {seen})")
            self.acquirer = self.harvester.create(index)
            self._configure(self.acquirer.remote_device.node_map)
            self.acquirer.start()
            info = devices[index]
            return f"{info.model} {info.serial_number}"
        except CameraUnavailable:
            raise
        except Exception as exc:  # harvesters and genicam raise their own types for a missing or busy device
            self.close_device()
            raise CameraUnavailable(f"harvesters could not open the camera: {exc}") from None

    def _configure(self, nodemap: Any) -> None:
        for names, value in feature_settings(self.params):
            if not any(self._set(nodemap, n, value) for n in names):
                self.node.log.warning("camera has no writable feature %s; %r not applied", "/".join(names), value)

    @staticmethod
    def _set(nodemap: Any, name: str, value: Any) -> bool:
        node = getattr(nodemap, name, None)
        if node is None:
            return False
        try:
            if value == "execute":
                node.execute()
            else:
                node.value = value
        except Exception:  # not writable in this state, or out of range: the caller logs it
            return False
        return True

    def grab(self, timeout_s: float) -> tuple[np.ndarray, int] | None:
        try:
            buffer = self.acquirer.try_fetch(timeout=timeout_s)
        except Exception as exc:
            raise CameraUnavailable(f"harvesters reported: {exc}") from None
        if buffer is None:
            return None
        with buffer:
            component = buffer.payload.components[0]
            shape = (component.height, component.width) + ((3,) if component.num_components_per_pixel == 3 else ())
            image = np.array(component.data, copy=True).reshape(shape)
            return image, int(getattr(buffer, "timestamp_ns", 0) or buffer.timestamp)

    def close_device(self) -> None:
        if self.acquirer is None:
            return
        try:
            self.acquirer.stop()
            self.acquirer.destroy()
        except Exception:
            pass  # a camera that is gone cannot be stopped any further
        self.acquirer = None

    def close(self) -> None:
        super().close()
        self.harvester.reset()
