"""Every CTest test is labelled either `unit` or `e2e`, never both and never neither, so that
`ctest -L unit` and `ctest -L e2e` split the suite. Reads `ctest --show-only=json-v1` of the
build tree. Usage: ctest_labels_test.py CTEST BUILD_DIR
"""

import json
import subprocess
import sys


def main() -> int:
    ctest, build_dir = sys.argv[1], sys.argv[2]
    listing = subprocess.run([ctest, "--test-dir", build_dir, "--show-only=json-v1"],
                             check=True, capture_output=True, text=True, timeout=50).stdout
    tests = json.loads(listing)["tests"]
    wrong = []
    for test in tests:
        labels = set()
        for prop in test.get("properties", []):
            if prop["name"] == "LABELS":
                labels.update(prop["value"])
        kinds = labels & {"unit", "e2e"}
        if len(kinds) != 1:
            wrong.append(f"{test['name']}: labels {sorted(labels)}")
    print(f"{len(tests)} tests, {len(wrong)} without exactly one of unit / e2e")
    for line in wrong:
        print("  " + line)
    return 1 if wrong or not tests else 0


if __name__ == "__main__":
    sys.exit(main())
