"""Placeholder: to be replaced by the physics engineer."""


def main(argv=None):
    print("placeholder")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
