"""python -m studies: the main job, the paper reproduced (studies.paper.reproduce)."""

from studies.paper.reproduce import main

if __name__ == "__main__":
    main()
