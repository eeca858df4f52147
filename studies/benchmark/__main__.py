"""python -m studies.benchmark: the benchmark (studies.benchmark)."""

from studies.benchmark import main

if __name__ == "__main__":
    main()
