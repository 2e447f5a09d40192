"""Where quad-sitl differs from ArduCopter, scenario by scenario: the key of the result that
differs, whether on purpose ("deliberate") or not yet ("open", with where it is tracked), and
why. ``docs/compatibility.md`` prints these; a difference named nowhere fails the suite."""

NO_SMART_RTL = (
    "deliberate",
    "quad-sitl has no SmartRTL mode (it records no breadcrumb path), so it does what ArduCopter "
    "does when SmartRTL cannot start, and says so in ArduCopter's words",
)

FINAL_LAND = (
    "deliberate",
    "quad-sitl reports the mission's last LAND as reached when it disarms on landing (its "
    "tests, MAVProxy users and the mission's end wait for it); ArduCopter ends the mission at "
    "that disarm without a MISSION_ITEM_REACHED for it",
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
        "final_land_reported": FINAL_LAND,
        "said_mission_complete": (
            "deliberate",
            'quad-sitl also says "Mission complete" when the last item is done (its own '
            "tests and MAVProxy users wait for it); ArduCopter ends a mission that lands "
            "with the disarm alone",
        ),
    },
    "do_after_jump": {"final_land_reported": FINAL_LAND},
    "partial_write_in_auto": {"final_land_reported": FINAL_LAND},
}
