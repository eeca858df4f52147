"""python -m studies: the main job, the paper reproduced (studies.reproduce)."""

from studies.reproduce import main

if __name__ == "__main__":
    main()
