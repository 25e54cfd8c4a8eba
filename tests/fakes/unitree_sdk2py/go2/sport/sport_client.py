from _log import note


class SportClient:
    """Same method names and argument order as unitree_sdk2py's Go2 SportClient."""

    def SetTimeout(self, timeout: float) -> None:
        note("unitree", "SetTimeout", timeout)

    def Init(self) -> None:
        note("unitree", "Init")

    def Move(self, vx: float, vy: float, vyaw: float) -> int:
        note("unitree", "Move", vx, vy, vyaw)
        return 0

    def StopMove(self) -> int:
        note("unitree", "StopMove")
        return 0

    def Damp(self) -> int:
        note("unitree", "Damp")
        return 0
