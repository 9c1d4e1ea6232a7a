"""The `pylon` camera node: Basler cameras through Basler's own SDK (pypylon).

Install with ``pip install 'swarmbus[pylon]'``. With ``PYLON_CAMEMU=1`` in the environment the SDK offers an
emulated camera, which serves image files when its features say so (``TestImageSelector = "Off"``,
``ImageFileMode = "On"``, ``ImageFilename = DIR``), so a rig profile can be tried without a camera.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swarmbus.contract.errors import SwarmbusError

from .machine_vision import CameraUnavailable, MachineVisionCamera, MachineVisionParams, feature_settings


def _pylon() -> tuple[Any, Any]:
    try:
        from pypylon import genicam, pylon
    except ImportError:
        raise SwarmbusError("the pylon camera plugin needs Basler's pypylon SDK: pip install 'swarmbus[pylon]'.") \
            from None
    return pylon, genicam


def set_feature(nodemap: Any, name: str, value: Any, genicam: Any) -> bool:
    """Set one GenICam feature by name (enumerations by their symbolic name, commands with ``"execute"``);
    False when the camera has no such writable feature."""
    node = nodemap.GetNode(name)
    if node is None or not genicam.IsWritable(node):
        return False
    if isinstance(node, genicam.ICommand) or value == "execute":
        node.Execute()
    elif isinstance(node, genicam.IEnumeration) or isinstance(value, str):
        node.FromString(str(value))
    else:
        node.SetValue(value)
    return True


class PylonCamera(MachineVisionCamera):
    """Publishes frames of a Basler camera (USB3 Vision or GigE) through pypylon, stamped by the camera.

    Model: the newest image is taken at each tick (``GrabStrategy_LatestImageOnly``, so a slow consumer sees
    dropped frames, never a backlog). Exposure, gain, frame rate, region of interest and pixel format are
    set at open where the camera has them (a missing one is logged); ``features`` sets any further GenICam
    feature. Frames carry the camera's timestamp mapped onto the host's clock. A grab that fails, a camera
    unplugged mid-run and one that returns are handled by the shared loop (see ``machine_vision``).
    """

    name = "pylon"
    Params = MachineVisionParams

    def __init__(self, params: MachineVisionParams, node: Any) -> None:
        super().__init__(params, node)
        self.pylon, self.genicam = _pylon()
        self.camera: Any = None

    def open_device(self) -> str:
        pylon, genicam = self.pylon, self.genicam
        try:
            factory = pylon.TlFactory.GetInstance()
            devices = factory.EnumerateDevices()
            wanted = [d for d in devices if not self.params.serial or d.GetSerialNumber() == self.params.serial]
            if not wanted:
                seen = ", ".join(f"{d.GetModelName()} {d.GetSerialNumber()}" for d in devices) or "none"
                raise CameraUnavailable(f"no Basler camera{' with serial ' + self.params.serial if self.params.serial else ''} "
                                        f"found (cameras seen: {seen}); check the cable, or set PYLON_CAMEMU=1 "
                                        f"for the SDK's emulated camera")
            self.camera = pylon.InstantCamera(factory.CreateDevice(wanted[0]))
            self.camera.Open()
            self._configure()
            self.camera.StartGrabbing(pylon.GrabStrategy_LatestImageOnly)
        except genicam.GenericException as exc:
            self.close_device()
            raise CameraUnavailable(f"the pylon SDK refused: {exc}") from None
        info = self.camera.GetDeviceInfo()
        return f"{info.GetModelName()} {info.GetSerialNumber()}"

    def _configure(self) -> None:
        nodemap, genicam = self.camera.GetNodeMap(), self.genicam
        for names, value in feature_settings(self.params):
            try:
                done = any(set_feature(nodemap, n, value, genicam) for n in names)
            except genicam.GenericException as exc:
                raise CameraUnavailable(f"setting {names[0]} = {value!r} failed: {exc}") from None
            if not done:
                self.node.log.warning("camera has no writable feature %s; %r not applied", "/".join(names), value)
        tick = nodemap.GetNode("GevTimestampTickFrequency")
        if tick is not None and genicam.IsReadable(tick) and self.params.timestamp_hz:
            self.clock.ticks_per_s = float(tick.GetValue())

    def grab(self, timeout_s: float) -> tuple[np.ndarray, int] | None:
        pylon, genicam = self.pylon, self.genicam
        try:
            if self.camera.IsCameraDeviceRemoved():
                raise CameraUnavailable("the camera was unplugged or powered off")
            result = self.camera.RetrieveResult(int(timeout_s * 1000), pylon.TimeoutHandling_Return)
        except genicam.GenericException as exc:
            raise CameraUnavailable(f"the pylon SDK reported: {exc}") from None
        if result is None or not result.IsValid():
            return None
        try:
            if not result.GrabSucceeded():
                self.node.log.debug("grab failed: %s", result.ErrorDescription)
                return None
            return np.array(result.Array, copy=True), int(result.TimeStamp)
        finally:
            result.Release()

    def close_device(self) -> None:
        if self.camera is None:
            return
        try:
            if self.camera.IsGrabbing():
                self.camera.StopGrabbing()
            self.camera.Close()
            self.camera.DestroyDevice()
        except self.genicam.GenericException:
            pass  # a camera that is gone cannot be closed any further
        self.camera = None
