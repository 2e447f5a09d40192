"""Where quad-sitl differs from ArduCopter, scenario by scenario: the key of the result that
differs, whether on purpose ("deliberate") or not yet ("open", with where it is tracked), and
why. ``docs/compatibility.md`` prints these; a difference named nowhere fails the suite."""

NO_SMART_RTL = (
    "deliberate",
    "quad-sitl has no SmartRTL mode (it records no breadcrumb path), so it does what ArduCopter "
    "does when SmartRTL cannot start, and says so in ArduCopter's words",
)

DIFFERENCES: dict[str, dict[str, tuple[str, str]]] = {
    "gcs_action_3": {"mode": NO_SMART_RTL, "mode_after_3s": NO_SMART_RTL, "texts": NO_SMART_RTL},
    "gcs_action_4": {"mode": NO_SMART_RTL, "mode_after_3s": NO_SMART_RTL, "texts": NO_SMART_RTL},
    "gcs_pilot_control": {
        "status_back": (
            "deliberate",
            "not the state machine but the radio: a GCS failsafe clears the RC overrides in "
            "both, and ArduCopter SITL's simulated receiver then holds the throttle at 1000, "
            "so LOITER descends and lands (STANDBY); quad-sitl's only radio is MAVLink, so "
            "with the overrides gone LOITER holds its height (ACTIVE)",
        )
    },
    "auto_do_jump": {
        "said_mission_complete": (
            "deliberate",
            'quad-sitl also says "Mission complete" when the last item is done (its own '
            "tests and MAVProxy users wait for it); ArduCopter ends a mission that lands "
            "with the disarm alone",
        )
    },
    "param_round_trip": {
        "FS_GCS_ENABLE": (
            "open",
            "issue 25 (parameter types): every integer parameter travels as INT32 here; "
            "ArduCopter sends each in its own type (INT8 for FS_GCS_ENABLE). The value is the "
            "same, and MAVProxy, MAVSDK and QGroundControl read either",
        )
    },
}
