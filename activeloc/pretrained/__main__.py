import sys

from activeloc.pretrained import main

sys.exit(main())
