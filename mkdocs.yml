# The documentation site: `mkdocs build --strict` (tests/test_docs.py builds it too).
site_name: HLTP++ and fasnn
docs_dir: docs
site_dir: site
theme: readthedocs
# Every page under docs/ is in the site, ordered by file name after index.md; no hand-kept nav.
validation:
  links:
    # The pages link to the README, fasnn's page and results/, which live beside docs/ in the
    # repository and are not site pages; tests/test_docs.py checks every such link resolves.
    not_found: info
    anchors: warn
    unrecognized_links: warn
markdown_extensions:
  - tables
  - toc:
      permalink: true
      # GitHub's heading anchors (no collapsed hyphens), so one link works on GitHub and on the site.
      slugify: !!python/object/apply:pymdownx.slugs.slugify {kwds: {case: lower}}
