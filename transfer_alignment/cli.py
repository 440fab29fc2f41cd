"""The `transfer-alignment` command."""


def main(argv=None) -> int:
    print("transfer-alignment")
    return 0
