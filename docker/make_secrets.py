"""Per-user passwords of a compose or multi-host run: the router's dictionary and one password file per user.

    python docker/make_secrets.py [--scenario trinity] [--out secrets]

writes OUT/credentials.txt (`user:password` lines, for the router only) and OUT/<user> (that user's
bare password) for every role of the scenario and for conductor, operator, recorder and router.
Passwords already in OUT/credentials.txt are kept, so running it again (or for another scenario)
only adds the users that are missing. The folder is made 0700: it is what keeps other local users
out. The files in it are 0644 so that a container's user, whatever the host user's uid, can read
the one file bind-mounted into it.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bus.acl import Credentials
from bus.errors import ScenarioError
from scenarios.loader import load_scenario

DICTIONARY = "credentials.txt"


def make_secrets(scenario_name: str, out: Path) -> list[str]:
    """Write the secrets folder `out` for the roles of `scenario_name`; returns the users, sorted."""
    roles = list(load_scenario(scenario_name).role_names)
    dictionary = out / DICTIONARY
    kept = Credentials.read(dictionary).passwords if dictionary.exists() else {}
    fresh = Credentials.generate(roles).passwords
    passwords = {user: kept.get(user, password) for user, password in fresh.items()}
    passwords.update(kept)
    out.mkdir(parents=True, exist_ok=True)
    out.chmod(0o700)
    Credentials(passwords).write(dictionary)
    dictionary.chmod(0o644)
    for user, password in passwords.items():
        path = out / user
        path.write_text(password + "\n")
        path.chmod(0o644)
    return sorted(passwords)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="trinity", help="scenario name or TOML path (default trinity)")
    parser.add_argument("--out", default="secrets", help="the secrets folder (default secrets)")
    args = parser.parse_args(argv)
    try:
        users = make_secrets(args.scenario, Path(args.out))
    except ScenarioError as exc:
        print(f"make_secrets: error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.out}: {DICTIONARY} and a password file for each of {', '.join(users)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
