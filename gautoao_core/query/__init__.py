"""Query stage: part selection, relevancy, two-stage query, part pose."""
