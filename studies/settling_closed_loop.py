"""python -m studies.settling_closed_loop: the closed loop's settling runs alone
(studies.beyond.settling.closed_loop_command)."""

from studies.beyond.settling.closed_loop_command import main, run

__all__ = ["main", "run"]

if __name__ == "__main__":
    main()
